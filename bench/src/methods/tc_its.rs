//! TC+ITS: trajectory clustering, then ITS on each cluster's representative.
//!
//! In: the scene and ε. Clustering is greedy, in node order: the first node not yet in a
//! cluster becomes the representative of a new cluster, and every other unclustered node whose
//! trajectory stays within ε of the representative's at every frame joins it. Candidates are
//! found through a uniform grid of cell ε over frame 0 (a node within ε at every frame is within
//! ε at frame 0), so the clustering costs O(nodes × neighbours × frames), not O(nodes²).
//! This is simpler than Rosen & Popescu's entropy-minimising clustering; it keeps their
//! criterion (nodes sharing one trajectory within ε).
//!
//! Each cluster is then one ITS track through the representative's positions, with keys chosen
//! so that interpolation stays within ε of every member at every frame.
//!
//! Out: `TCI1` header, cluster count, per node its cluster index (varint, clusters numbered in
//! order of their representative), then one track per cluster (see `its`).

use std::collections::HashMap;

use anyhow::{bail, Result};
use crb_encoder::scene::Scene;
use rayon::prelude::*;

use super::its::{read_track, simplify, write_track};
use super::{dist, node_major, probe_order, Budget, Encoded, Method, Shape};
use crate::bytes::{expect_header, write_header, ReadExt, Reader, Writer};

const MAGIC: &[u8; 4] = b"TCI1";

/// The TC+ITS method.
pub struct TcIts;

/// Greedy clusters: `(cluster of each node, members of each cluster, representative first)`.
pub fn cluster(traj: &[[f32; 3]], frames: usize, nodes: usize, eps: f64) -> (Vec<u32>, Vec<Vec<u32>>) {
    let cell = |p: [f32; 3]| p.map(|c| (f64::from(c) / eps).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for i in 0..nodes {
        grid.entry(cell(traj[i * frames])).or_default().push(i as u32);
    }
    let order = probe_order(frames);
    let mut of = vec![u32::MAX; nodes];
    let mut clusters: Vec<Vec<u32>> = Vec::new();
    for i in 0..nodes {
        if of[i] != u32::MAX {
            continue;
        }
        let id = clusters.len() as u32;
        of[i] = id;
        let mut members = vec![i as u32];
        let ti = &traj[i * frames..(i + 1) * frames];
        let c = cell(ti[0]);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else { continue };
                    for &j in list {
                        let j = j as usize;
                        if of[j] != u32::MAX {
                            continue;
                        }
                        let tj = &traj[j * frames..(j + 1) * frames];
                        if order.iter().all(|&f| dist(ti[f], tj[f]) <= eps) {
                            of[j] = id;
                            members.push(j as u32);
                        }
                    }
                }
            }
        }
        clusters.push(members);
    }
    (of, clusters)
}

impl Method for TcIts {
    fn name(&self) -> &str {
        "TC+ITS"
    }

    fn encode(&self, scene: &Scene, eps: f64, _budget: &Budget) -> Result<Encoded> {
        let traj = node_major(scene);
        let f = scene.frames;
        let (of, clusters) = cluster(&traj, f, scene.nodes, eps);
        let tr = |i: u32| &traj[i as usize * f..(i as usize + 1) * f];
        let keys: Vec<Vec<u32>> = clusters
            .par_iter()
            .map(|m| {
                let members: Vec<&[[f32; 3]]> = m.iter().map(|&i| tr(i)).collect();
                simplify(tr(m[0]), &members, eps)
            })
            .collect();
        let mut w = Writer::new();
        write_header(&mut w, MAGIC, scene.frames, scene.nodes);
        w.varint(clusters.len() as u64);
        for &c in &of {
            w.varint(u64::from(c));
        }
        for (m, k) in clusters.iter().zip(&keys) {
            write_track(&mut w, tr(m[0]), k);
        }
        let mut enc = Encoded { bytes: w.buf, ..Default::default() };
        enc.info.clusters = Some(clusters.len());
        enc.info.its_keys = Some(keys.iter().map(Vec::len).sum());
        Ok(enc)
    }

    fn decode(&self, bytes: &[u8], shape: Shape) -> Result<Vec<f32>> {
        let mut r = Reader::new(bytes, "TC+ITS stream");
        expect_header(&mut r, MAGIC, shape.frames, shape.nodes)?;
        let n_clusters = r.index(shape.nodes + 1, "cluster count")?;
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_clusters];
        for i in 0..shape.nodes {
            members[r.index(n_clusters, "cluster index")?].push(i);
        }
        if shape.nodes > 0 && members.iter().any(Vec::is_empty) {
            bail!("empty cluster");
        }
        let mut out = vec![0f32; shape.len()];
        for m in &members {
            read_track(&mut r, shape.frames, |t, p| {
                for &i in m {
                    out[(t * shape.nodes + i) * 3..][..3].copy_from_slice(&p);
                }
            })?;
        }
        r.finish()?;
        Ok(out)
    }
}
