"""The post-processing of generated motion, whole or as a stream: smoothing (t2f.smooth), the
whole dog on the floor or in a ballistic flight (t2f.ground), planted paws pinned
(t2f.footlock), and grounded again (a pin held back by a leg at full stretch can lift the
dog's lowest paw off the floor).

``PostStream`` gives what ``postprocess`` gives on the whole clip, piece by piece and in
constant memory, so an hour-long session needs no more than a minute: each stage holds only
the frames it still needs (smoothing its kernel's radius, grounding up to a quiet cut, the paw
pinning its state).  The output lags the input by those frames.
"""
from __future__ import annotations

from t2f.dogmotion import DogMotion, concat_motions
from t2f.footlock import FootLocker, lock_feet
from t2f.ground import GroundStream, ground
from t2f.smooth import SmoothStream, smooth_motion


def postprocess(m: DogMotion, smooth: bool, footlock: bool) -> DogMotion:
    """The whole clip post-processed (see the module)."""
    if smooth:
        m = smooth_motion(m)
    if footlock:
        m = ground(lock_feet(ground(m, lift=False)))
    return m


class _LockStream:
    """lock_feet piece by piece: the pins' state carries over (it looks only backwards)."""

    def __init__(self):
        self.locker: FootLocker | None = None

    def push(self, m: DogMotion) -> DogMotion:
        if self.locker is None:          # at the motion's rate, as lock_feet on the whole clip
            self.locker = FootLocker(m.fps)
        return lock_feet(m, self.locker)

    def flush(self) -> None:
        return None


class PostStream:
    """push() raw frames in order, get the post-processed frames that are final; flush() at
    the end for the rest.  Every frame comes out exactly once, in order."""

    #: frames gathered before the stages run: each run costs about as much as 30 frames do
    BATCH_FRAMES = 120

    def __init__(self, smooth: bool, footlock: bool):
        self._waiting: list[DogMotion] = []
        self._n_waiting = 0
        self.stages = ([SmoothStream()] if smooth else []) + \
            ([GroundStream(lift=False), _LockStream(), GroundStream(lift=True)] if footlock else [])
        self.n_in = self.n_out = 0

    def push(self, m: DogMotion) -> DogMotion | None:
        self.n_in += m.n_frames
        self._waiting.append(m)
        self._n_waiting += m.n_frames
        if self._n_waiting < self.BATCH_FRAMES:
            return None
        return self._out(self._run())

    def _run(self) -> DogMotion | None:
        m = concat_motions(self._waiting)
        self._waiting, self._n_waiting = [], 0
        for st in self.stages:
            if m is None or not m.n_frames:
                return None
            m = st.push(m)
        return m

    def flush(self) -> DogMotion | None:
        """The frames still held, each stage's flush fed through the stages after it."""
        outs = [self._run()] if self._waiting else []
        for i, st in enumerate(self.stages):
            m = st.flush()
            for later in self.stages[i + 1:]:
                if m is None or not m.n_frames:
                    break
                m = later.push(m)
            outs.append(m)
        return self._out(concat_motions(outs))

    def _out(self, m: DogMotion | None) -> DogMotion | None:
        if m is not None and m.n_frames:
            self.n_out += m.n_frames
            return m
        return None
