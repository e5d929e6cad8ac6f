//! GPU kernels against their CPU twins and the exact CPU tests, and whole encodes on both
//! backends. Run on any machine through Mesa's lavapipe (`WGPU_BACKEND=vulkan`).
//!
//! Adapter policy: with `CI=true` a missing adapter fails the test; elsewhere the test prints
//! why it skips and passes.

use crb_decoder::rng::SplitMix64;
use crb_decoder::transform::Affine;
use glam::{Quat, Vec3};

use super::crb_division::{self, DivisionQuery};
use super::device::{Gpu, GpuScene};
use super::error_kernel::{self, ErrorKernel, Query, NONE};
use super::srb_kernel::{self, SrbKernel};
use super::GpuBackend;
use crate::backend::Backend as _;
use crate::context::Context;
use crate::error_eval::{first_miss, pair_rigid};
use crate::rigid_fit::Transforms;
use crate::{encode, encode_with, BackendChoice, EncodeOptions, Profile, Scene};

/// A device, or `None` (after saying why) outside CI.
fn test_gpu(test: &str) -> Option<Gpu> {
    match Gpu::new() {
        Ok(gpu) => {
            eprintln!("{test}: on {}", gpu.adapter_name);
            Some(gpu)
        }
        Err(e) => {
            let ci = std::env::var("CI").is_ok_and(|v| v == "true" || v == "1");
            assert!(!ci, "{test}: CI=true and no GPU adapter: {e} (install mesa-vulkan-drivers and set WGPU_BACKEND=vulkan)");
            eprintln!("{test}: SKIPPED, no GPU adapter: {e}");
            None
        }
    }
}

/// Nodes on a few rigid clusters moving apart with some jitter, so error tests land on both
/// sides of ε, often close to it.
fn random_scene(frames: usize, nodes: usize, seed: u64) -> Scene {
    let mut rng = SplitMix64::new(seed);
    let mut r = || rng.next_f32();
    let base: Vec<Vec3> = (0..nodes).map(|_| Vec3::new(r(), r(), r()) * 2.0 - Vec3::ONE).collect();
    let jitter: Vec<Vec3> = (0..nodes * frames).map(|_| (Vec3::new(r(), r(), r()) - Vec3::splat(0.5)) * 0.004).collect();
    let mut positions = Vec::with_capacity(frames * nodes * 3);
    for f in 0..frames {
        for (i, p) in base.iter().enumerate() {
            let k = (i % 4) as f32;
            let rot = Quat::from_axis_angle(Vec3::new(1.0, k, 0.5).normalize(), 0.02 * f as f32 * (k + 1.0));
            let x = rot * *p + Vec3::new(0.01 * k * f as f32, 0.0, 0.0) + if f > 0 { jitter[i * frames + f] } else { Vec3::ZERO };
            positions.extend_from_slice(&x.to_array());
        }
    }
    Scene { frames, nodes, positions: positions.into(), frame_rate: 30.0, ..Default::default() }
}

/// The four cluster motions, as the true rigid transforms rounded to binary32.
fn cluster_motions(frames: usize) -> Vec<Vec<Affine>> {
    (0..4)
        .map(|k| {
            let k = k as f32;
            (0..frames)
                .map(|f| {
                    let rot = Quat::from_axis_angle(Vec3::new(1.0, k, 0.5).normalize(), 0.02 * f as f32 * (k + 1.0));
                    let m = glam::Mat3::from_quat(rot).transpose().to_cols_array();
                    Affine { m, t: [0.01 * k * f as f32, 0.0, 0.0] }
                })
                .collect()
        })
        .collect()
}

#[test]
fn error_kernel_matches_its_twin_and_the_exact_test_across_chunks() {
    let Some(gpu) = test_gpu("error_kernel") else { return };
    let (frames, nodes) = (24, 6000);
    let scene = random_scene(frames, nodes, 7);
    let ctx = Context::new(&scene, 0.0025, Profile::Paper).unwrap();
    // 64 KiB chunks: 227 nodes each, so queries span 27 chunks.
    let gs = GpuScene::upload(gpu, &ctx, Some(64 << 10)).unwrap();
    assert!(gs.chunks.len() > 20, "{} chunks", gs.chunks.len());
    let motions = cluster_motions(frames);
    let refs: Vec<Transforms> = motions.iter().map(|m| Transforms::Held(m)).collect();
    let rows = error_kernel::motion_rows(&refs);
    let mut rng = SplitMix64::new(11);
    let queries: Vec<Query> = (0..40_000)
        .map(|_| {
            let node = (rng.next_f32() * nodes as f32) as u32 % nodes as u32;
            let f0 = (rng.next_f32() * frames as f32) as u32 % frames as u32;
            Query { node, motion: node % 4, f0, f1: frames as u32 }
        })
        .collect();
    let lo2 = error_kernel::sure_bound2(&gs, ctx.eps);
    let kernel = ErrorKernel::new(&gs.gpu.device);
    let gpu_raw = kernel.first_suspicious(&gs, frames as u32, &rows, &queries, lo2).unwrap();
    let cpu_raw = error_kernel::first_suspicious_cpu(&ctx, &rows, &queries, lo2, None);
    // Tolerance: the twin and the kernel may differ only where a binary32 squared distance
    // lies within 1e-5 (relative) of the bound, i.e. a few ulps (a fused multiply-add).
    let mut differ = 0;
    for ((q, &g), &c) in queries.iter().zip(&gpu_raw).zip(&cpu_raw) {
        if g != c {
            differ += 1;
            let f = g.min(c) as usize;
            let d2 = crate::error_eval::dist2(refs[q.motion as usize].at(f).apply(ctx.reference[q.node as usize]), ctx.trajectory(q.node)[f]);
            assert!((d2 / f64::from(lo2) - 1.0).abs() < 1e-5, "{q:?}: gpu {g} cpu {c}, d2 {d2} vs {lo2}");
        }
    }
    assert!(differ <= queries.len() / 1000, "{differ} differences");
    // Both sides of the bound are exercised, and confirmed answers are the CPU's, exactly.
    let misses = gpu_raw.iter().filter(|&&f| f != NONE).count();
    assert!(misses > 1000 && misses < queries.len() - 1000, "{misses} of {} reported", queries.len());
    let confirmed = error_kernel::confirm(&ctx, &refs, &queries, &gpu_raw);
    for (q, got) in queries.iter().zip(&confirmed) {
        let want = first_miss(&ctx, q.node, refs[q.motion as usize], q.f0 as usize..frames).map(|f| f as u32);
        assert_eq!(*got, want, "{q:?}");
    }
    // Probe mode (yes/no over all frames, coarse to fine): same tolerance, exact verdicts.
    let whole: Vec<Query> = queries.iter().map(|q| Query { f0: 0, f1: frames as u32, ..*q }).collect();
    let order = error_kernel::probe_frames(&ctx);
    let gpu_any = kernel.any_suspicious(&gs, frames as u32, &rows, &whole, lo2, &order).unwrap();
    let cpu_any = error_kernel::first_suspicious_cpu(&ctx, &rows, &whole, lo2, Some(&order));
    let differ = gpu_any.iter().zip(&cpu_any).filter(|(a, b)| a != b).count();
    assert!(differ <= whole.len() / 1000, "{differ} probe-mode differences");
    let verdicts = error_kernel::confirm_fits(&ctx, &refs, &whole, &gpu_any);
    for (q, &ok) in whole.iter().zip(&verdicts) {
        assert_eq!(ok, crate::error_eval::node_fits(&ctx, q.node, refs[q.motion as usize]), "{q:?}");
    }
}

#[test]
fn error_kernel_handles_more_than_one_dispatch_row() {
    let Some(mut gpu) = test_gpu("dispatch rows") else { return };
    let (frames, nodes) = (4, 300);
    let scene = random_scene(frames, nodes, 3);
    let ctx = Context::new(&scene, 0.0035, Profile::Paper).unwrap();
    let real_limit = gpu.max_workgroups;
    // 65,535 workgroups per dimension hold 4.19 M queries of 64; 4.3 M need a second row.
    let count = 65_535 * 64 + 70_000;
    let full = std::env::var("CRB_GPU_FULL_DISPATCH").is_ok() || real_limit <= 65_535;
    if !full {
        gpu.max_workgroups = 65_535;
    }
    let gs = GpuScene::upload(gpu, &ctx, None).unwrap();
    let motions = cluster_motions(frames);
    let refs: Vec<Transforms> = motions.iter().map(|m| Transforms::Held(m)).collect();
    let rows = error_kernel::motion_rows(&refs);
    let queries: Vec<Query> = (0..count as u32).map(|k| Query { node: k % nodes as u32, motion: (k / 7) % 4, f0: k % frames as u32, f1: (k % frames as u32) + 1 }).collect();
    assert!(gs.gpu.grid(count as u32).1 >= 2, "needs two rows");
    let lo2 = error_kernel::sure_bound2(&gs, ctx.eps);
    let kernel = ErrorKernel::new(&gs.gpu.device);
    let got = kernel.first_suspicious(&gs, frames as u32, &rows, &queries, lo2).unwrap();
    // The pattern repeats every lcm(nodes, 28) queries: compare against the twin on one period
    // at the start and on the tail, which lives in the second row.
    let period = 2100;
    let want = error_kernel::first_suspicious_cpu(&ctx, &rows, &queries[..period], lo2, None);
    for (k, &g) in got.iter().enumerate() {
        assert_eq!(g, want[k % period], "query {k}");
    }
}

#[test]
fn srb_kernels_match_their_twins() {
    let Some(gpu) = test_gpu("srb_kernel") else { return };
    let (frames, nodes) = (20, 2000);
    let scene = random_scene(frames, nodes, 5);
    let ctx = Context::new(&scene, 0.004, Profile::Default).unwrap();
    let gs = GpuScene::upload(gpu, &ctx, Some(16 << 10)).unwrap();
    let kernel = SrbKernel::new(&gs.gpu.device);
    let mut rng = SplitMix64::new(2);
    let mut pick = || (rng.next_f32() * nodes as f32) as u32 % nodes as u32;
    let pairs: Vec<[u32; 2]> = (0..20_000).map(|_| [pick(), pick()]).collect();
    let lo = (ctx.eps - gs.margin(ctx.eps)) as f32 * (1.0 - 1e-6);
    let got = kernel.pairs(&gs, frames as u32, &pairs, lo, &ctx.probe_order).unwrap();
    let want = srb_kernel::pairs_cpu(&ctx, &pairs, lo);
    let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
    assert!(differ <= pairs.len() / 1000, "{differ} pair differences");
    // A pair the kernel passes is rigid by the exact test.
    for (p, &g) in pairs.iter().zip(&got) {
        if g == NONE {
            assert!(pair_rigid(&ctx, p[0], p[1]), "{p:?}");
        }
    }
    // Fits of cluster members (one cluster per body, nodes spread over several chunks).
    let bodies: Vec<Vec<u32>> = (0..50u32).map(|b| (0..24u32).map(|k| (b * 97 + k * 4 * 13) % nodes as u32 / 4 * 4 + b % 4).collect()).collect();
    let slices: Vec<&[u32]> = bodies.iter().map(|b| &b[..]).collect();
    let fitted = kernel.fit(&gs, &ctx, &slices).unwrap();
    for (b, nodes) in slices.iter().enumerate() {
        let twin = srb_kernel::fit_cpu(&ctx, nodes);
        for f in 0..frames {
            let (qg, mg) = fitted[b][f];
            let (qc, mc) = twin[f];
            // Tolerance: quaternions agree to 1e-4 (about 2e-4 rad; q and -q are one
            // rotation), means to 1e-5 scene units.
            let near = |s: f32| (0..4).map(|k| (qg[k] - s * qc[k]).powi(2)).sum::<f32>().sqrt() < 1e-4;
            assert!(near(1.0) || near(-1.0), "body {b} frame {f}: {qg:?} vs {qc:?}");
            assert!((0..3).all(|k| (mg[k] - mc[k]).abs() < 1e-5), "body {b} frame {f}: {mg:?} vs {mc:?}");
        }
    }
    // The fitted motions hold the cluster within ε nearly everywhere.
    let motions = srb_kernel::motions_from_fit(&ctx, &slices, &fitted);
    let held = slices.iter().zip(&motions).map(|(nodes, m)| nodes.iter().filter(|&&n| crate::error_eval::node_fits(&ctx, n, m.transforms(&ctx.transform_grid))).count()).sum::<usize>();
    assert!(held * 2 >= slices.len() * 24, "{held} nodes held");
}

#[test]
fn crb_division_matches_its_twin_and_the_cpu_tree() {
    let Some(gpu) = test_gpu("crb_division") else { return };
    let (frames, nodes) = (30, 1200);
    let scene = random_scene(frames, nodes, 9);
    let ctx = Context::new(&scene, 0.004, Profile::Paper).unwrap();
    let gs = GpuScene::upload(gpu, &ctx, Some(32 << 10)).unwrap();
    let kernel = crb_division::CrbDivision::new(&gs.gpu.device);
    let motions = cluster_motions(frames);
    let refs: Vec<Transforms> = motions.iter().map(|m| Transforms::Held(m)).collect();
    let rows = error_kernel::motion_rows(&refs);
    let queries: Vec<DivisionQuery> = (0..nodes as u32).map(|n| DivisionQuery { node: n, motion: (n / 3) % 4, f0: 1 + n % 5, slot: n % 37 }).collect();
    let lo2 = error_kernel::sure_bound2(&gs, ctx.eps);
    let uploaded = crb_division::UploadedMotions::new(&gs, frames as u32, &rows);
    let got = kernel.earliest(&gs, frames as u32, &uploaded, &queries, 37, lo2).unwrap();
    assert_eq!(got, crb_division::division_frames_cpu(&ctx, &rows, &queries, 37, lo2));
    // Whole CRB trees: bodies of one cluster each, several per cluster, as RBs.
    let bodies: Vec<crate::model::Body> = (0..12u32)
        .map(|b| {
            let nodes: Vec<u32> = (0..nodes as u32).filter(|n| n % 4 == b % 4 && (n / 4) % 3 == b / 4).collect();
            crate::model::Body { nodes, motion: crate::rigid_fit::Motion::from_affines(motions[(b % 4) as usize].clone()) }
        })
        .collect();
    let cpu = crate::crb_generation::generate(&ctx, &crate::backend::CpuBackend, &bodies).unwrap();
    let mut backend = GpuBackend::with_device(gs.gpu);
    backend.max_chunk_bytes = Some(32 << 10);
    backend.prepare(&ctx).unwrap();
    let gpu_tree = crate::crb_generation::generate(&ctx, &backend, &bodies).unwrap();
    assert_eq!(cpu.crbs, gpu_tree.crbs);
    assert_eq!(cpu.children, gpu_tree.children);
}

fn datasets() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/datasets")
}

/// Cut-down shared datasets (30 frames, every 4th node) on both backends: within ε,
/// deterministic, compression factors within 2 %; and with the fit on the CPU the GPU backend
/// writes the CPU backend's bytes exactly (every GPU decision was confirmed).
#[test]
fn shared_datasets_encode_alike_on_both_backends() {
    let Some(gpu) = test_gpu("end to end") else { return };
    let mut backend = GpuBackend::with_device(gpu);
    backend.batch_merges = true;
    let root = datasets();
    assert!(root.exists(), "the shared datasets are missing at {}", root.display());
    let eps = 0.01;
    for name in ["fem_bunny", "rigid_pile", "sph_dragon"] {
        let scene = crate::input::load(&root.join(name).join("positions.npy"), &crate::input::InputOptions::default()).unwrap();
        let nodes: Vec<usize> = (0..scene.nodes).step_by(4).collect();
        let cut = scene.subset(0..scene.frames.min(30), &nodes);
        let opts = EncodeOptions { eps, ..Default::default() };
        let cpu = encode(&cut, &EncodeOptions { backend: BackendChoice::Cpu, ..opts.clone() }).unwrap();
        let cpu_again = encode(&cut, &EncodeOptions { backend: BackendChoice::Cpu, ..opts.clone() }).unwrap();
        backend.fit_on_gpu = true;
        backend.max_chunk_bytes = None;
        let gpu = encode_with(&cut, &opts, &mut backend).unwrap();
        let gpu_again = encode_with(&cut, &opts, &mut backend).unwrap();
        backend.fit_on_gpu = false;
        backend.max_chunk_bytes = Some(64 << 10);
        let same = encode_with(&cut, &opts, &mut backend).unwrap();
        assert!(backend.scene().chunks.len() > 1, "{name}: chunking exercised");
        // Compact motions go to the kernels as they are made from the quantised transforms.
        let compact = encode_with(&cut, &EncodeOptions { low_memory: Some(true), ..opts.clone() }, &mut backend).unwrap();
        assert!(compact.bytes == cpu.bytes, "{name}: the gpu stages on compact motions differ from the cpu backend");
        for (what, out) in [("cpu", &cpu), ("gpu", &gpu)] {
            let file = crb_decoder::CrbFile::parse(&out.bytes).unwrap();
            let stats = crate::verify::measure(&file, &cut).unwrap();
            assert!(stats.max_error <= eps, "{name} {what}: max error {}", stats.max_error);
        }
        assert!(cpu.bytes == cpu_again.bytes, "{name}: cpu not deterministic");
        assert!(gpu.bytes == gpu_again.bytes, "{name}: gpu not deterministic");
        assert!(same.bytes == cpu.bytes, "{name}: gpu stages with the cpu fit differ from the cpu backend");
        let (a, b) = (cpu.report.compression_factor, gpu.report.compression_factor);
        eprintln!("{name}: cpu {a:.2}, gpu {b:.2} ({})", gpu.report.backend);
        assert!((a - b).abs() <= 0.02 * a.max(b), "{name}: compression {a:.2} (cpu) vs {b:.2} (gpu)");
        assert!(gpu.report.backend.starts_with("gpu"), "{}", gpu.report.backend);
    }
}
