"""Where the generator's two U-Nets run: torch eager (the reference) or ONNX Runtime.

Why a second runtime: a window is 2 x 25 network evaluations at batch 1, and on one CPU thread
each evaluation is mostly per-operator overhead.  ONNX Runtime fuses the graph and runs it
~1.5x faster (issue 13: stage 1 1.50 -> 1.01 ms, stage 2 2.87 -> 1.83 ms; outputs agree to
~2e-6, tests/test_runtime.py holds them to 1e-4).  Taking the timestep's work out of the graph
and writing Mish without Softplus (below) made a whole window another ~18 % faster (issue 17:
10 interleaved rounds of Generator.window, 163 -> 144 ms median on the 2-core CPU; positions
agree with the previous graph's to 5e-7 m).  torch stays the reference: every test of
the generator's numbers runs on it, and ``--runtime torch`` gives it back.

What is exported is ``TemporalUNet.forward(x_t, prepared=..., films=...)``: the sample's part
of the input convolution is a constant of the graph, the condition features (``prepare``, once
a window) an input, and so is what the timestep does to each block (``films``, computed once
per step value: the 25 timesteps of a sampler are always the same), so the sampler's calls
are the same in both runtimes.  The physics guidance
(t2f.physics) differentiates only through the forward kinematics of the x0 estimate, never
through the network, so no evaluation needs torch's autograd.

The graph of a checkpoint is exported once, at the first load, into the user cache
(``$T2F_CACHE/onnx`` or ``~/.cache/two2four/onnx``, named by a hash of the weights), never into
the package folder, which may be read-only.

Both runtimes evaluate the networks on ONE thread whatever ``--threads`` says
(:func:`one_thread`): a convolution split over two threads sums in another order (measured
1.3e-6 per evaluation), which after 50 evaluations a window and a rollout of windows is a
different BVH.  One thread is also the fastest here: two gain nothing at batch 1 and collapse
when the other core is busy.

torch is imported on first use, so a command's ``--help`` (which names the runtimes) stays fast.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

    from t2f.unet import TemporalUNet

#: the runtimes, fastest first (the default is the first one installed)
RUNTIMES = ("onnx", "torch")
#: ONNX opset of the exported graphs (Mish is an operator from 18 on)
OPSET = 18
#: bump when the exported graph changes, so old cache entries are not reused
EXPORT_VERSION = 2

Denoiser = Callable[["torch.Tensor", "torch.Tensor"], "torch.Tensor"]


def onnx_available() -> bool:
    """Whether ONNX Runtime and the onnx package (the exporter needs it) are installed."""
    return all(importlib.util.find_spec(m) is not None for m in ("onnxruntime", "onnx"))


def resolve_runtime(name: str | None, device: str | torch.device = "cpu") -> tuple[str, str | None]:
    """The runtime to use for ``name`` ("onnx", "torch", or None / "auto": the fastest that is
    available on ``device``) and a one-line note when the default fell back to torch (None
    otherwise).  An explicit "onnx" that cannot run is a ValueError naming the way out."""
    import torch
    if name not in (None, "auto", *RUNTIMES):
        raise ValueError(f"runtime must be one of auto, {', '.join(RUNTIMES)}; got {name!r}")
    on_cpu = torch.device(device).type == "cpu"
    if name == "onnx":
        if not on_cpu:
            raise ValueError(f"runtime onnx runs the networks on the CPU; on {device} use runtime torch")
        if not onnx_available():
            raise ValueError("runtime onnx needs onnxruntime and onnx (pip install onnxruntime onnx); "
                             "or use runtime torch")
        return "onnx", None
    if name == "torch":
        return "torch", None
    if not on_cpu:
        return "torch", None
    if onnx_available():
        return "onnx", None
    return "torch", ("onnxruntime is not installed: the generator runs on torch eager, ~1.5x slower "
                     "(pip install onnxruntime onnx)")


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """torch on one intra-op thread inside the block (restored after): the networks' output
    then does not depend on the thread count (see the module docstring)."""
    import torch
    n = torch.get_num_threads()
    if n != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if n != 1:
            torch.set_num_threads(n)


class TorchRunner:
    """The reference: the network itself, on ``device``, taking and giving CPU tensors."""

    name = "torch"

    def __init__(self, net: TemporalUNet, device: torch.device):
        self.net, self.device = net, device

    def prepare(self, cond: torch.Tensor, mask: torch.Tensor) -> tuple:
        return self.net.prepare(cond.to(self.device), mask.to(self.device))

    def denoiser(self, prepared: tuple) -> Denoiser:
        """``(x_t, t) -> x0`` with ``prepared`` (from :meth:`prepare`) as the conditions."""
        net, dev = self.net, self.device
        return lambda x, t: net(x.to(dev), t.to(dev), prepared=prepared).to(x.device)


def exp_mish(x: torch.Tensor) -> torch.Tensor:
    """Mish written as x * n / (n + 2) with n = e^x (e^x + 2), which is x * tanh(softplus(x))
    exactly (agrees to float rounding, ~1e-7); ONNX Runtime's Softplus is the slowest
    elementwise kernel of the graph (12 % of stage 2's time), its Exp is not.  x is clamped at
    20 before the exponent, where n / (n + 2) is already 1 in float32."""
    import torch
    e = torch.exp(torch.clamp(x, max=20.0))
    n = e * (e + 2)
    return x * (n / (n + 2))


def _prepared_module(net: TemporalUNet) -> torch.nn.Module:
    """``net.forward(x_t, prepared=..., films=...)`` as a module of plain inputs: the sample's
    part of the input convolution is held as a constant; the condition features and each
    block's (1 + scale, shift) of the timestep (``TemporalUNet.films``) are inputs, so the
    timestep MLP and the blocks' FiLM layers run once per step value, not once per
    evaluation.  Its Mish is :func:`exp_mish`; ``net`` itself is not changed."""
    import copy

    import torch
    twin = copy.deepcopy(net).eval()

    class Act(torch.nn.Module):
        def forward(self, x):
            return exp_mish(x)
    for blk in twin.blocks():
        blk.act = Act()

    class Prepared(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = twin
            self.register_buffer("wx", twin.inp.weight[:, : twin.cfg.x_ch].detach().clone().contiguous())

        def forward(self, x_t: torch.Tensor, cfeat: torch.Tensor, *films: torch.Tensor) -> torch.Tensor:
            pairs = [(films[i], films[i + 1]) for i in range(0, len(films), 2)]
            return self.net(x_t, None, prepared=(self.wx, cfeat), films=pairs)
    return Prepared().eval()


def film_names(net: TemporalUNet) -> list[str]:
    """The graph's timestep inputs: ``scale<k>`` (1 + scale) and ``shift<k>`` of block k."""
    return [f"{kind}{k}" for k in range(len(net.blocks())) for kind in ("scale", "shift")]


def film_inputs(net: TemporalUNet, t: torch.Tensor) -> list[torch.Tensor]:
    """The values of the inputs :func:`film_names` names, for the timesteps ``t`` (B,)."""
    import torch
    with torch.no_grad():
        return [f for pair in net.films(t.to(torch.long)) for f in pair]


def cache_dir() -> Path:
    """Where exported graphs are kept: ``$T2F_CACHE/onnx``, else the user cache."""
    env = os.environ.get("T2F_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "two2four"
    return base / "onnx"


def weights_key(net: TemporalUNet) -> str:
    """A hash of everything the exported graph depends on: config, weights, exporter versions."""
    import torch
    h = hashlib.sha256(repr((sorted(net.cfg.to_dict().items()), torch.__version__, OPSET, EXPORT_VERSION)).encode())
    for k, v in net.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:24]


def export_onnx(net: TemporalUNet, path: Path, frames: int = 32) -> Path:
    """Export ``net`` (its prepared forward) to ``path``, atomically (a concurrent run sees the
    whole file or none).  ``frames``: the example window length (the batch is dynamic)."""
    import warnings

    import torch
    path.parent.mkdir(parents=True, exist_ok=True)
    mod = _prepared_module(net)
    x = torch.zeros(1, frames, net.cfg.x_ch)
    cfeat = torch.zeros(1, net.cfg.width, frames)
    films = film_inputs(net, torch.full((1,), 500, dtype=torch.long))
    names = film_names(net)
    fd, tmp = tempfile.mkstemp(suffix=".onnx.tmp", dir=path.parent)
    os.close(fd)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")        # the exporter's notes on its legacy path
            torch.onnx.export(mod, (x, cfeat, *films), tmp, dynamo=False, opset_version=OPSET,
                              input_names=["x_t", "cfeat", *names], output_names=["x0"],
                              dynamic_axes={k: {0: "b"} for k in ("x_t", "cfeat", *names, "x0")})
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


class OnnxRunner:
    """The network as an ONNX Runtime session on one thread, exported on first use (cached)."""

    name = "onnx"

    def __init__(self, net: TemporalUNet, folder: Path | None = None):
        import onnxruntime as ort
        self.net = net
        self.path = (folder or cache_dir()) / f"unet_{weights_key(net)}.onnx"
        if not self.path.is_file():
            export_onnx(net, self.path)
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3
        self.session = ort.InferenceSession(str(self.path), so, providers=["CPUExecutionProvider"])
        self._names = film_names(net)
        self._films: dict[tuple[int, ...], dict[str, np.ndarray]] = {}   # by timesteps

    def films(self, t: torch.Tensor) -> dict[str, np.ndarray]:
        """The graph's timestep inputs for the timesteps ``t`` (B,), computed once per value."""
        key = tuple(int(v) for v in t.reshape(-1))
        if key not in self._films:
            self._films[key] = {n: np.ascontiguousarray(f.numpy(), dtype=np.float32)
                                for n, f in zip(self._names, film_inputs(self.net, t))}
        return self._films[key]

    def prepare(self, cond: torch.Tensor, mask: torch.Tensor) -> tuple:
        return self.net.prepare(cond, mask)

    def denoiser(self, prepared: tuple) -> Denoiser:
        cfeat = np.ascontiguousarray(prepared[1].detach().numpy(), dtype=np.float32)
        run, films = self.session.run, self.films

        import torch

        def fn(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            out = run(None, {"x_t": np.ascontiguousarray(x.numpy(), dtype=np.float32), "cfeat": cfeat,
                             **films(t)})[0]
            return torch.from_numpy(out)
        return fn


def make_runner(runtime: str, net: TemporalUNet, device: str | torch.device = "cpu"):
    """The runner of ``net`` on ``runtime`` ("torch" or "onnx", see :func:`resolve_runtime`)."""
    import torch
    if runtime == "torch":
        return TorchRunner(net, torch.device(device))
    if runtime == "onnx":
        return OnnxRunner(net)
    raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}; got {runtime!r}")


def note(prog: str, message: str | None) -> None:
    """The fallback note, one line on stderr (nothing when there is none)."""
    if message:
        print(f"{prog}: note: {message}", file=sys.stderr)
