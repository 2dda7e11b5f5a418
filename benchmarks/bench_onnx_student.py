"""ONNX Runtime against PyTorch for a distilled camera student's forward on the CPU (issue 23 §2).

    pip install onnxruntime onnx onnxscript      # benchmark-only: not dependencies of choreocam
    python benchmarks/bench_onnx_student.py [--preset paper] [--windows 71]

Exports one student step (condition encoding + denoising with the guidance weights as input; random weights)
with ``torch.onnx.export(dynamo=True)``, checks that ONNX Runtime's output agrees with PyTorch's (the bar for
adopting it: 1e-4), and times both on ``--windows`` windows (71: a 3-minute song). Exits cleanly when
onnxruntime is not installed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset  # noqa: E402
from choreocam.training.camera_distill import student_of  # noqa: E402


class _Step(torch.nn.Module):
    def __init__(self, model: CameraDenoiser) -> None:
        super().__init__()
        self.model = model

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, pose: torch.Tensor, music: torch.Tensor,
                w: torch.Tensor) -> torch.Tensor:
        return self.model.denoise(x_t, t, self.model.encode_conditions(pose, music), guidance=w)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--windows", type=int, default=71)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    try:
        import onnxruntime as ort
    except ImportError:
        print("onnxruntime is not installed (pip install onnxruntime onnx onnxscript): nothing measured")
        return
    torch.manual_seed(0)
    step = _Step(student_of(CameraDenoiser(camera_denoiser_preset(args.preset))).eval()).eval()
    b = args.windows
    inputs = (torch.randn(b, 150, 8), torch.full((b,), 500, dtype=torch.long), torch.randn(b, 150, 180),
              torch.randn(b, 150, 35), torch.tensor([1.75, 1.0]))
    names = ["x_t", "t", "pose", "music", "w"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "student.onnx"
        t0 = time.perf_counter()
        torch.onnx.export(step, inputs, str(path), dynamo=True, input_names=names)
        export_s = time.perf_counter() - t0
        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        wanted = {i.name for i in sess.get_inputs()}
        feeds = {k: v.numpy() for k, v in zip(names, inputs, strict=True) if k in wanted}
        with torch.no_grad():
            ref = step(*inputs).numpy()
        diff = float(np.abs(sess.run(None, feeds)[0] - ref).max())
        times = {}
        for label, fn in (("PyTorch", lambda: step(*inputs)), ("ONNX Runtime", lambda: sess.run(None, feeds))):
            with torch.no_grad():
                fn()
                t0 = time.perf_counter()
                for _ in range(args.repeats):
                    fn()
            times[label] = (time.perf_counter() - t0) / args.repeats
    print(f"# {args.preset} student, one forward (encode + denoise) of {b} windows, torch {torch.__version__}, "
          f"onnxruntime {ort.__version__}, {torch.get_num_threads()} threads; export {export_s:.1f} s")
    print("| runtime | seconds per forward | speed-up |")
    print("|---|---|---|")
    for label, sec in times.items():
        print(f"| {label} | {sec:.3f} | {times['PyTorch'] / sec:.2f}× |")
    print(f"max |ONNX Runtime − PyTorch| = {diff:.1e} (the bar: 1e-4)")


if __name__ == "__main__":
    main()
