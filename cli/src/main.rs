//! `crb`: the command line. Thin: argument parsing, progress and printing; the work, including
//! atomic output files, is in the `crb-encoder` library.
//!
//! Exit codes: 0 success, 1 a check failed (`verify` over ε), 2 bad usage, bad input or an
//! output that cannot be written.

use std::fmt::Write as _;
use std::io::{self, Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, Context as _};
use clap::{Parser, Subcommand};
use crb_decoder::{CrbFile, Limits, StreamDecoder};
use crb_encoder::input::{self, InputOptions};
use crb_encoder::{atomic_file, encode, gltf_export, output, procedural, verify, BackendChoice, EncodeError, EncodeReport, EncodeRequest, RequestError, Scene, Spelling, UnassignedCost};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(name = "crb", version, about = "Compress time-varying 3D data (meshes, particles) with a hard error bound")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct EncodeArgs {
    /// Worker threads (default: all cores; at most 4 per core).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar and no summary line.
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    // Neither --eps nor --eps-rel is required by clap: `crb encode --list-animations` needs
    // neither, and clap cannot name that flag here, as `crb demo` shares these arguments;
    // `run` validates the request before it reads the scene.
    #[command(flatten)]
    request: RequestArgs,
}

/// The encoder's options, one `--flag VALUE` each, from [`EncodeRequest::OPTIONS`] and parsed
/// by the request itself, so that a bad value reads as it does in the service and in Python.
/// A refusal waits for [`validated`](Self::validated), to be one line like crb's other errors.
struct RequestArgs(Result<EncodeRequest, RequestError>);

impl RequestArgs {
    /// The request, checked as far as it can be without the scene.
    fn validated(&self) -> Result<&EncodeRequest, Failure> {
        let refused = |e: &RequestError| Failure::from(anyhow!(e.message(Spelling::Flag)));
        let request = self.0.as_ref().map_err(refused)?;
        request.validate().map_err(|e| refused(&e))?;
        Ok(request)
    }
}

impl clap::FromArgMatches for RequestArgs {
    fn from_arg_matches(matches: &clap::ArgMatches) -> Result<RequestArgs, clap::Error> {
        let given = EncodeRequest::OPTIONS.iter().filter_map(|o| Some((o.name, matches.get_one::<String>(o.name)?)));
        Ok(RequestArgs(EncodeRequest::from_pairs(given)))
    }

    fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = RequestArgs::from_arg_matches(matches)?;
        Ok(())
    }
}

impl clap::Args for RequestArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        EncodeRequest::OPTIONS.iter().fold(cmd, |cmd, o| {
            let mut help = o.help.to_string();
            let choices = o.choices();
            if !choices.is_empty() {
                help += &format!(" [possible values: {}]", choices.join(", "));
            }
            if let Some(default) = o.default_value() {
                help += &format!(" [default: {default}]");
            }
            let flag = o.spelled(Spelling::Flag).trim_start_matches('-').to_string();
            // Negative numbers are values, refused by the request with its own message.
            cmd.arg(clap::Arg::new(o.name).long(flag).value_name(o.value_name).help(help).allow_negative_numbers(true))
        })
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        RequestArgs::augment_args(cmd)
    }
}

#[derive(Subcommand)]
enum Command {
    /// Encode a scene (.npy, .pc2, .mdd, .pvd, .glb/.gltf, a directory or glob of .ply/.obj/.vtk/.vtu/.vtp frames, a .zip of .ply/.obj frames) into a .crb file.
    Encode {
        /// Input scene.
        input: PathBuf,
        /// Output .crb file (replaced atomically; it may not be one of the inputs).
        #[arg(short, long, required_unless_present = "list_animations")]
        output: Option<PathBuf>,
        /// Triangles (.npy int32 [F,3]) to store with the scene.
        #[arg(long)]
        faces: Option<PathBuf>,
        /// Colours (.npy uint8 [nodes,3]) to store with the scene.
        #[arg(long)]
        colors: Option<PathBuf>,
        /// Mesh (.obj) giving faces and colours to a .pc2 cache.
        #[arg(long)]
        topology: Option<PathBuf>,
        /// Playback rate, frames per second (for .glb/.gltf input: the sampling rate too).
        #[arg(long, visible_alias = "fps")]
        frame_rate: Option<f32>,
        /// For .glb/.gltf input: the animation to play, by name or index (from 0), or `all`
        /// for every one at once from time 0. Default: the first.
        #[arg(long, value_name = "NAME|INDEX|all")]
        animation: Option<input::AnimationChoice>,
        /// For .glb/.gltf input: list its animations (index, name, duration) and exit.
        #[arg(long, conflicts_with = "output")]
        list_animations: bool,
        #[command(flatten)]
        args: EncodeArgs,
    },
    /// Decode a .crb file to .npy, .pc2, .mdd, .pvd (with a folder of .vtp frames) or a directory of .ply frames.
    Decode {
        /// Input .crb file.
        input: PathBuf,
        /// Output path; its extension picks the format. `x.npy` also gets `faces.npy` and
        /// `colors.npy` beside it when the file has faces and colours; a directory gets
        /// `frame_00000.ply`, ...; `x.pvd` gets the folder `x/` of `frame_00000.vtp`, ...
        /// Every file is replaced atomically.
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing faces.npy or colors.npy (with other contents) beside a .npy
        /// output, or a non-empty output directory; without it crb refuses, as those are files
        /// you did not name.
        #[arg(long)]
        force: bool,
    },
    /// Print a .crb file's header, counts and bytes per section.
    Inspect {
        /// Input .crb file.
        input: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Measure a .crb file against the original scene; exit code 1 if the error passes ε.
    Verify {
        /// The .crb file.
        input: PathBuf,
        /// The original scene it was encoded from (float64 .npy is measured in float64; a
        /// .glb/.gltf is sampled at the .crb's frame rate).
        original: PathBuf,
        /// For a .glb/.gltf original: the animation it was encoded with (as `crb encode
        /// --animation` takes it).
        #[arg(long)]
        animation: Option<input::AnimationChoice>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Export a .crb file to glTF 2.0 (.glb, or .gltf with a .bin beside it): one skinned mesh,
    /// a joint per rigid body and per unassigned node, sampled at every frame.
    Export {
        /// Input .crb file.
        input: PathBuf,
        /// Output .glb or .gltf (replaced atomically).
        #[arg(short, long)]
        output: PathBuf,
        /// For .gltf: put the buffer inside the JSON (base64) instead of a .bin beside it.
        #[arg(long)]
        embed: bool,
        /// Compress the buffer with EXT_meshopt_compression (lossless; about a third of the
        /// size; loaders need meshoptimizer's decoder, e.g. three.js's MeshoptDecoder).
        #[arg(long)]
        meshopt: bool,
        /// Print the export report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the encoder service: the HTTP API under /v1, the web page at /, and (unless
    /// --workers 0) the workers, on a job queue in --data-dir (or a shared PostgreSQL).
    Serve(crb_service::ServeArgs),
    /// Run workers for a scaled-out service: take jobs from a shared PostgreSQL queue, encode,
    /// and store the results where the fronts (`crb serve --queue ... --workers 0`) read them.
    Worker(crb_service::WorkerArgs),
    /// One encode of the service, in a process of its own (started by workers).
    #[command(hide = true)]
    JobEncode {
        /// The job, as JSON.
        job: String,
    },
    /// Generate the procedural demo scene (rigid boxes, a waving sheet, particles), encode it,
    /// and print the summary and `inspect`.
    Demo {
        /// Output .crb file.
        #[arg(short, long, default_value = "demo.crb")]
        output: PathBuf,
        /// Also write the uncompressed scene here (.npy).
        #[arg(long)]
        scene_output: Option<PathBuf>,
        #[command(flatten)]
        args: EncodeArgs,
    },
}

/// Why crb stops early.
enum Failure {
    /// An error, with the exit code it should produce.
    Error { code: u8, error: anyhow::Error },
    /// Whoever read standard output stopped (`crb inspect | head`): not an error.
    StdoutClosed,
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Failure {
        Failure::Error { code: 2, error: e.into() }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Held to the end: the private runtime directory lives as long as crb does.
    let _runtime_dir = match &cli.command {
        Command::Encode { args, .. } | Command::Demo { args, .. } if args.request.0.as_ref().is_ok_and(|r| r.backend != BackendChoice::Cpu) => quiet_gpu_probe(),
        _ => None,
    };
    match run(cli) {
        Ok(()) | Err(Failure::StdoutClosed) => ExitCode::SUCCESS,
        Err(Failure::Error { code, error }) => {
            let chain: Vec<String> = error.chain().map(|e| e.to_string()).collect();
            eprintln!("crb: error: {}", chain.join(": "));
            ExitCode::from(code)
        }
    }
}

/// Looking for a GPU adapter makes Mesa's Wayland client print `error: XDG_RUNTIME_DIR is
/// invalid or not set in the environment` (twice) on headless machines, which reads as crb's
/// error. When the variable is unset or not an absolute directory, point it at a private
/// empty one (mode 0700, removed on exit): the probe then finds no compositor, quietly. This
/// runs before any thread or wgpu call, so changing the environment is race-free.
fn quiet_gpu_probe() -> Option<tempfile::TempDir> {
    let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_absolute() && Path::new(&d).is_dir());
    if valid {
        return None;
    }
    let dir = tempfile::Builder::new().prefix("crb-runtime-").tempdir().ok()?;
    std::env::set_var("XDG_RUNTIME_DIR", dir.path());
    Some(dir)
}

/// Every byte crb prints on standard output goes through here. A full disk (`> /dev/full`) is
/// an error; a closed pipe ends crb quietly with success, as Unix tools do.
fn emit(text: &str) -> Result<(), Failure> {
    let mut out = io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Err(Failure::StdoutClosed),
        Err(e) => Err(anyhow!(e).context("cannot write to standard output").into()),
    }
}

/// [`emit`] of a value as pretty JSON and a newline.
fn emit_json(value: &impl serde::Serialize) -> Result<(), Failure> {
    emit(&format!("{}\n", serde_json::to_string_pretty(value)?))
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Encode { input, output, faces, colors, topology, frame_rate, animation, list_animations: _, args } => {
            let Some(output) = output else {
                return run_list_animations(&input);
            };
            args.request.validated()?;
            let inputs: Vec<&Path> = [Some(&input), faces.as_ref(), colors.as_ref(), topology.as_ref()].into_iter().flatten().map(PathBuf::as_path).collect();
            refuse_overwriting_inputs(&output, &inputs)?;
            let scene = input::load(&input, &InputOptions { faces, colors, topology, frame_rate, animation: animation.unwrap_or_default(), self_contained: false })?;
            run_encode(&scene, &input.display().to_string(), &output, &args)
        }
        Command::Decode { input, output, force } => run_decode(&input, &output, force),
        Command::Inspect { input, json } => run_inspect(&input, json),
        Command::Verify { input, original, animation, json } => run_verify(&input, &original, animation.unwrap_or_default(), json),
        Command::Export { input, output, embed, meshopt, json } => run_export(&input, &output, embed, meshopt, json),
        Command::Serve(args) => Ok(runtime()?.block_on(crb_service::serve(args))?),
        Command::Worker(args) => Ok(runtime()?.block_on(crb_service::work(args))?),
        Command::JobEncode { job } => {
            let job: crb_service::encode_process::EncodeJob = serde_json::from_str(&job).context("job-encode: unreadable job")?;
            std::process::exit(i32::from(crb_service::encode_process::run(&job)))
        }
        Command::Demo { output, scene_output, args } => {
            args.request.validated()?;
            let scene = procedural::demo_scene();
            if let Some(path) = scene_output {
                write_scene(&scene, &path)?;
            }
            run_encode(&scene, "the demo scene", &output, &args)?;
            run_inspect(&output, false)
        }
    }
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().context("cannot start the async runtime")
}

/// Whether `a` and `b` name one file (the same inode on Unix, so `./x`, `x` and a hard link
/// all match); false when either does not exist.
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => (x.dev(), x.ino()) == (y.dev(), y.ino()),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// `crb encode scene.glb --list-animations`: one line per animation, as `--animation` names them.
fn run_list_animations(path: &Path) -> Result<(), Failure> {
    let list = input::animations(path)?;
    let mut s = String::new();
    if list.is_empty() {
        let _ = writeln!(s, "{}: no animations", path.display());
    }
    for a in &list {
        let _ = writeln!(s, "{a}");
    }
    emit(&s)
}

/// Refuses to write `output` over any of `inputs` (`crb encode x.npy -o x.npy`).
fn refuse_overwriting_inputs(output: &Path, inputs: &[&Path]) -> Result<(), Failure> {
    match inputs.iter().find(|i| same_file(output, i)) {
        Some(i) => Err(anyhow!("{}: the output is the input {}; choose another output path", output.display(), i.display()).into()),
        None => Ok(()),
    }
}

fn read_crb(path: &Path) -> Result<CrbFile, Failure> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(CrbFile::parse(&bytes).with_context(|| format!("{}", path.display()))?)
}

fn write_scene(scene: &Scene, path: &Path) -> Result<(), Failure> {
    let mut sink = output::create_sink(path, scene.frames, scene.nodes, scene.faces.as_deref(), scene.colors.as_deref())?;
    for f in 0..scene.frames {
        sink.write_frame(scene.frame(f))?;
    }
    sink.finish()?;
    Ok(())
}

/// Most worker threads `--threads` takes: 4 per core. More only costs memory (every rayon
/// worker has its own stack) and time; `--threads 100000` would exhaust the machine.
fn max_threads() -> usize {
    4 * std::thread::available_parallelism().map_or(1, usize::from)
}

fn run_encode(scene: &Scene, source: &str, out_path: &Path, args: &EncodeArgs) -> Result<(), Failure> {
    if let Some(n) = args.threads {
        let max = max_threads();
        if n == 0 || n > max {
            return Err(anyhow!("--threads {n}: give 1 to {max} (4 per core)").into());
        }
        rayon::ThreadPoolBuilder::new().num_threads(n).build_global().context("cannot start the worker threads")?;
    }
    let bar = (!args.quiet).then(|| {
        let bar = ProgressBar::new(crb_encoder::pipeline::STAGES.len() as u64);
        bar.set_style(ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}").expect("valid template"));
        bar.enable_steady_tick(std::time::Duration::from_millis(100));
        bar
    });
    let on_stage = bar.clone().map(|bar| {
        Arc::new(move |stage: &str, done: f64| {
            let name = stage.replace('_', " ");
            let message = if done > 0.0 { format!("{name} {:.0}%", 100.0 * done) } else { name };
            if done == 0.0 && !bar.message().is_empty() {
                bar.inc(1);
            }
            bar.set_message(message);
        }) as crb_encoder::pipeline::StageCallback
    });
    // Only what depends on the scene can fail here (eps_rel × its diagonal): name it.
    let mut opts = args.request.validated()?.options(scene).map_err(|e| anyhow!(e.message(Spelling::Flag)).context(source.to_string()))?;
    opts.on_stage = on_stage;
    let start = Instant::now();
    let result = encode(scene, &opts);
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let encoded = result.map_err(|e| match e {
        // These name their own file, or are about the machine, not the scene.
        EncodeError::Input(_) | EncodeError::NoGpuAdapter(_) | EncodeError::Gpu(_) => anyhow!(e),
        _ => anyhow!(e).context(source.to_string()),
    })?;
    atomic_file::write(out_path, &encoded.bytes).with_context(|| format!("cannot write {}", out_path.display()))?;
    if args.json {
        emit_json(&encoded.report)
    } else if !args.quiet {
        emit(&summary(&encoded.report, start.elapsed().as_secs_f64()))
    } else {
        Ok(())
    }
}

fn summary(r: &EncodeReport, seconds: f64) -> String {
    // The rigid bodies found were dropped where every node unassigned coded smaller.
    let chosen = match r.unassigned_bytes {
        Some(UnassignedCost::Exact(_)) if r.rbs == 0 => " (every node unassigned: smaller than the rigid bodies found)",
        _ => "",
    };
    format!(
        "{} nodes × {} frames: {} RBs, {} CRBs, {} UNs{chosen}; {} bytes, compression {:.1}:1; max error {:.6} (ε {}); {:.2} s on {}\n",
        r.nodes, r.frames, r.rbs, r.crbs, r.uns, r.bytes, r.compression_factor, r.errors.max_error, r.eps, seconds, r.backend
    )
}

fn run_export(input: &Path, out_path: &Path, embed: bool, meshopt: bool, json: bool) -> Result<(), Failure> {
    refuse_overwriting_inputs(out_path, &[input])?;
    let file = read_crb(input)?;
    let storage = if embed { gltf_export::BinStorage::Embedded } else { gltf_export::BinStorage::Sidecar };
    let (report, written) = gltf_export::write(&file, out_path, storage, meshopt).map_err(|e| match e {
        gltf_export::GltfExportError::Io { .. } | gltf_export::GltfExportError::UnknownExtension(_) => anyhow!(e),
        e => anyhow!(e).context(input.display().to_string()),
    })?;
    if json {
        return emit_json(&report);
    }
    let paths: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    emit(&format!(
        "{}: {} joints ({} rigid bodies, {} unassigned nodes), {} bytes of buffer, decomposition error ≤ {:.3e}\n",
        paths.join(" + "),
        report.joints,
        report.rb_joints,
        report.un_joints,
        report.bin_bytes,
        report.max_decomposition_error
    ))
}

/// Bytes of the `.crb` read at a time by `crb decode`.
const DECODE_READ_BYTES: usize = 1 << 20;

/// Decodes block by block as the file is read, writing each frame once its block is in and
/// then releasing it ([`StreamDecoder::windowed`]): memory holds about one block of positions,
/// however long the file.
fn run_decode(input: &Path, out_path: &Path, force: bool) -> Result<(), Failure> {
    refuse_overwriting_inputs(out_path, &[input])?;
    let context = || format!("{}", input.display());
    let mut reader = std::fs::File::open(input).with_context(|| format!("cannot read {}", input.display()))?;
    let mut stream = StreamDecoder::windowed(Limits::default());
    let mut chunk = vec![0u8; DECODE_READ_BYTES];
    let mut sink: Option<Box<dyn output::FrameSink>> = None;
    let (mut buf, mut written) = (Vec::new(), 0u32);
    loop {
        let n = reader.read(&mut chunk).with_context(|| format!("cannot read {}", input.display()))?;
        if n == 0 {
            break;
        }
        stream.push(&chunk[..n]).with_context(context)?;
        let Some(file) = stream.file() else { continue };
        let h = file.header();
        if sink.is_none() {
            sink = Some(output::create_sink_with(out_path, h.frames as usize, h.nodes as usize, file.faces(), file.colors(), force).map_err(|e| match e {
                output::OutputError::WouldReplace { .. } => anyhow!("{e}; pass --force to replace it"),
                e => anyhow!(e),
            })?);
            buf = vec![0f32; h.nodes as usize * 3];
        }
        let out = sink.as_mut().expect("made above");
        while written < file.frames_ready() {
            file.frame_into(written, &mut buf).with_context(context)?;
            out.write_frame(&buf)?;
            written += 1;
        }
        stream.release_frames_before(written);
    }
    // A file that ends early names where.
    stream.into_file().with_context(context)?;
    sink.expect("a complete file has its tables").finish()?;
    Ok(())
}

fn run_inspect(input: &Path, json: bool) -> Result<(), Failure> {
    let file = read_crb(input)?;
    let h = file.header();
    let bytes = std::fs::metadata(input).with_context(|| format!("cannot read {}", input.display()))?.len();
    let t = file.tables();
    let stored: u64 = t.uns.iter().map(|u| u64::from(h.frames - u.rigid_end)).sum();
    let cf = h.raw_bytes() as f64 / bytes as f64;
    let max_live = (0..h.frames).map(|f| file.live_crb_count(f)).max().unwrap_or(0);
    if json {
        let sections: serde_json::Map<String, serde_json::Value> = file.section_sizes().iter().map(|(n, b)| (n.clone(), (*b).into())).collect();
        return emit_json(&serde_json::json!({
            "version": format!("{}.{}", crb_decoder::format::VERSION_MAJOR, h.version_minor),
            "profile": h.profile.name(),
            "nodes": h.nodes, "frames": h.frames, "eps": h.eps, "units": h.units, "frame_rate": h.frame_rate,
            "bbox_min": h.bbox_min, "bbox_max": h.bbox_max,
            "bytes": bytes, "raw_bytes": h.raw_bytes(), "compression_factor": cf,
            "rbs": h.rb_count, "crbs": h.crb_count, "uns": h.un_count, "max_live_crbs": max_live,
            "un_stored_node_frames": stored, "faces": file.faces().map_or(0, |f| f.len()), "has_colors": h.has_colors(),
            "block_frames": h.block_frames, "sections": sections,
        }));
    }
    // Writing to a String cannot fail.
    let mut s = String::new();
    let _ = writeln!(s, "{}: crb {}.{}, profile {}", input.display(), crb_decoder::format::VERSION_MAJOR, h.version_minor, h.profile.name());
    let _ = writeln!(s, "  {} nodes × {} frames at {} fps, ε = {} {}", h.nodes, h.frames, h.frame_rate, h.eps, h.units);
    let _ = writeln!(s, "  bounding box {:?} .. {:?}", h.bbox_min, h.bbox_max);
    let _ = writeln!(s, "  {} RBs, {} CRBs (at most {max_live} live), {} UNs ({stored} stored node-frames)", h.rb_count, h.crb_count, h.un_count);
    let _ = writeln!(s, "  {} faces, colours: {}", file.faces().map_or(0, |f| f.len()), if h.has_colors() { "yes" } else { "no" });
    let _ = writeln!(s, "  {bytes} bytes, raw float32 {} bytes, compression {cf:.1}:1", h.raw_bytes());
    for (name, b) in file.section_sizes() {
        let _ = writeln!(s, "    {name}  {b:>12} bytes  {:5.1} %", *b as f64 * 100.0 / bytes as f64);
    }
    emit(&s)
}

fn run_verify(input: &Path, original: &Path, animation: input::AnimationChoice, json: bool) -> Result<(), Failure> {
    let file = read_crb(input)?;
    // A glTF original is sampled, so at the rate it was encoded at.
    let scene = input::load(original, &InputOptions { frame_rate: Some(file.header().frame_rate), animation, ..InputOptions::default() })?;
    let stats = verify::measure(&file, &scene).with_context(|| format!("{} against {}", input.display(), original.display()))?;
    let eps = file.header().eps;
    let ok = stats.max_error <= eps;
    if json {
        emit_json(&serde_json::json!({
            "max_error": stats.max_error, "mean_error": stats.mean_error, "rms_error": stats.rms_error,
            "eps": eps, "within_bound": ok, "worst_frame": stats.worst.0, "worst_node": stats.worst.1,
            "non_finite": stats.non_finite,
        }))?;
    } else {
        emit(&format!(
            "max error {:.6}, mean {:.6}, rms {:.6} (ε {eps}): {}\n",
            stats.max_error,
            stats.mean_error,
            stats.rms_error,
            if ok { "within the bound" } else { "OVER THE BOUND" }
        ))?;
    }
    if ok {
        return Ok(());
    }
    let (frame, node) = stats.worst;
    let what = if stats.non_finite > 0 {
        format!("{} node-frames decode to a non-finite error, the first at frame {frame}, node {node}", stats.non_finite)
    } else {
        format!("max error {:.6} at frame {frame}, node {node} exceeds ε = {eps}", stats.max_error)
    };
    Err(Failure::Error { code: 1, error: anyhow!("{}: {what} (against {})", input.display(), original.display()) })
}
