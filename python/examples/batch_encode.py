"""Encodes every `.npy` scene of a folder to `.crb`, several at a time.

    python batch_encode.py SCENES_DIR OUT_DIR [--eps-rel 0.001] [--workers 4]

Each `NAME.npy` (`[frames, nodes, 3]`, float32 or float64) becomes `OUT_DIR/NAME.crb`, and one
summary line per scene is printed as it finishes.

A plain `ThreadPoolExecutor` is enough: `crb.encode` releases the GIL while it encodes, so the
threads really run at once (and each encode is itself parallel over the cores, on the CPU).
`encode_scene` is an ordinary function of paths, so it runs unchanged on a cluster: with Ray,
`ray.get([ray.remote(encode_scene).remote(src, dst, 0.001) for src, dst in jobs])`; with Dask,
`dask.compute(*[dask.delayed(encode_scene)(src, dst, 0.001) for src, dst in jobs])`. Neither
needs anything more than `crb` installed on the workers.
"""

import argparse
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np

import crb


def encode_scene(src: Path, dst: Path, eps_rel: float) -> crb.EncodeReport:
    """Encodes the scene in `src` to `dst` with ε = `eps_rel` × its bounding-box diagonal."""
    # A memory map: the encoder copies what it needs, the file is not read twice.
    positions = np.load(src, mmap_mode="r")
    data, report = crb.encode_report(positions, eps_rel=eps_rel)
    dst.write_bytes(data)
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", type=Path, help="folder of .npy scenes")
    parser.add_argument("out", type=Path, help="folder for the .crb files (created)")
    parser.add_argument("--eps-rel", type=float, default=0.001, help="error bound as a fraction of each scene's diagonal")
    parser.add_argument("--workers", type=int, default=4, help="scenes encoded at once")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        jobs = {pool.submit(encode_scene, src, args.out / f"{src.stem}.crb", args.eps_rel): src for src in sorted(args.scenes.glob("*.npy"))}
        for job in as_completed(jobs):
            r = job.result()
            print(f"{jobs[job].name}: {r.nodes} nodes × {r.frames} frames, {r.bytes} bytes ({r.compression_factor:.1f}:1), max error {r.max_error:.3g} ≤ ε {r.eps:.3g}, {r.seconds:.2f} s")


if __name__ == "__main__":
    main()
