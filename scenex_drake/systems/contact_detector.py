"""ContactDetector: Mahalanobis outlier test on tactile frames (Sec. IV-B, Eq. 1, 3)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from scenex_drake.core.haptic import (
    HapticConfig,
    NoiseProfile,
    log_likelihoods,
    mahalanobis_one,
    profile_threshold,
)
from scenex_drake.core.tactile import fired_centroid
from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import HapticReading, TouchEvent, abstract_port_model


class ContactDetector(LeafSystem):
    """Calibrates a noise profile per pad at start-up, then flags contacts.

    From ``calibration_start`` on, the first ``n_calibration`` frames of each
    pad, sampled every ``period`` seconds, are taken as no-contact frames;
    when the last one arrives the profile N(mu, Sigma) and the threshold phi
    of each pad are fitted (``core.haptic``) and kept in discrete state (mean,
    Cholesky factor, phi). From then on every output is computed from the
    current input frames. Before that, the outputs say "no contact" and the
    likelihoods are uninformative (1, 1).

    The combined measurement z_t is "contact" when any pad's distance
    exceeds its phi. The likelihoods reported are those of the pad with the
    largest log-likelihood ratio log P(h|occ) - log P(h|emp) (the pad that
    fired, or the one closest to firing).

    Input ports:
        <name>_pressure: BasicVector(k_i), pad i's taxel frame (Pa).
        sample_index: BasicVector(1), the frames' sample index (the
            TactileArray's); unconnected: the time in periods (and then
            ``indexed`` must be False).
        body_poses: list of RigidTransform X_WB per BodyIndex (optional), to
            locate a contact in world.

    Output ports:
        haptic: HapticReading, the verdict with its log-likelihoods (what
            the planner reads; the ports below are for inspection).
        contact: BasicVector(1), z_t (1.0 contact, 0.0 no contact).
        pad_contact: BasicVector(n_pads), per pad d_i > phi_i (1.0 / 0.0).
        fired_pad: BasicVector(1), index (in ``pad_sizes`` order) of the pad
            that decided a contact, -1.0 when z_t is "no contact".
        distances: BasicVector(n_pads), Mahalanobis distances d_i (Eq. 1).
        likelihoods: BasicVector(2), [P(h|occ), P(h|emp)] (Eq. 3) of the
            deciding pad, for Eq. 2. P(h|emp) underflows to 0 for d > ~1490.
        thresholds: BasicVector(n_pads), phi_i (0 before calibration).
        calibrated: BasicVector(1), 1.0 once the profiles are fitted.
    """

    def __init__(
        self,
        pad_sizes: dict[str, int],
        period: float = 0.01,
        n_calibration: int = 50,
        calibration_start: float | None = None,
        config: HapticConfig | None = None,
        min_consecutive: int = 1,
        pad_frames=None,
        pad_grids=None,
        name: str = "contact_detector",
        port_suffix: str = "_pressure",
        indexed: bool = False,
        window: int = 1,
    ):
        """
        Args:
            pad_sizes: {pad name: number of taxels}, in output order, e.g.
                ``{"proximal": 84, "distal": 78}``.
            period: frame period (s); match the TactileArray's.
            n_calibration: N, no-contact frames per pad for the profile (>= 6).
            calibration_start: time of the first calibration frame (s);
                default one period, so the first frame read is the sensor's
                sample at t = 0.
            config: haptic model choices (threshold, covariance rule, P(h|occ)).
            min_consecutive: z_t = contact only when some pad exceeds phi in
                this many consecutive frames (1 = every frame on its own); a
                lone outlier frame then reads as no contact with equal
                likelihoods, i.e. no evidence either way.
            pad_frames: (BodyIndex, X_BP) of each pad's frame P
                (``TactileArray.pad_frames``) and pad_grids: their TaxelGrids;
                with both (and ``body_poses`` connected) a confirmed contact
                is located at the fired taxels' centroid, in world.
            name: the system's name.
            port_suffix: input port ``<pad><suffix>``; the same test serves
                other signals, e.g. the arm's external joint torques
                (``{"torque_external": 7}``, suffix ``""``) as a collision detector.
            indexed: ``sample_index`` will be connected (to the sampler of the
                frames). The outputs then change only with the frames and this
                system's state, not with time: they are not recomputed at
                every step of the plant in between.
            window: W > 1 adds a second test on the mean of the last W frames,
                whose distance ``sqrt(W) ||L^-1 (mean - mu)||`` has the
                single frame's distribution under white noise, so the same
                phi holds; a pad's distance is the larger of the two. A small
                force held for a few frames (a light object pushed along) is
                W-fold clearer in the mean than in one frame. 1: off.
        """
        super().__init__()
        self.set_name(name)
        if not pad_sizes:
            raise ScenexError("contact detector needs at least one pad")
        if not period > 0:
            raise ScenexError(f"contact detector period must be positive seconds, got {period!r}")
        if int(n_calibration) < 6:
            raise ScenexError(f"contact detector n_calibration must be >= 6 frames, got {n_calibration!r}")
        if int(min_consecutive) < 1:
            raise ScenexError(f"contact detector min_consecutive must be >= 1 frame, got {min_consecutive!r}")
        if int(window) < 1 or int(window) != window:
            raise ScenexError(f"contact detector window must be an integer >= 1 frame, got {window!r}")
        self._w = int(window)
        self._m = int(min_consecutive)
        self._names = tuple(pad_sizes)
        self._sizes = tuple(int(pad_sizes[n]) for n in self._names)
        self._n_cal = int(n_calibration)
        self._cfg = config or HapticConfig()
        start = period if calibration_start is None else float(calibration_start)
        if start < 0:
            raise ScenexError(f"contact detector calibration_start must be >= 0 s, got {calibration_start!r}")

        self._period = float(period)
        self._indexed = bool(indexed)
        self._pad_frames = list(pad_frames) if pad_frames is not None else None
        self._pad_grids = list(pad_grids) if pad_grids is not None else None
        self._inputs = [self.DeclareVectorInputPort(f"{n}{port_suffix}", k) for n, k in zip(self._names, self._sizes)]
        self._index_in = self.DeclareVectorInputPort("sample_index", 1)
        self._poses_in = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        # [frames collected, calibrated flag, consecutive exceeding frames up to the last counted
        #  frame, sample index of that frame, contacts confirmed]
        self._meta = self.DeclareDiscreteState([0.0, 0.0, 0.0, -1.0, 0.0])
        # the latest confirmed contact: [frame, time, pad, log P(h|occ), log P(h|emp), p_WC (3), n_W (3)]
        self._latch = self.DeclareDiscreteState(np.concatenate([[-1.0, np.nan, -1.0, 0.0, 0.0], np.full(6, np.nan)]))
        # per pad: [calibration frames N*k | mu k | chol k*k | phi | shrinkage]
        self._pad_state = [self.DeclareDiscreteState(self._n_cal * k + k + k * k + 2) for k in self._sizes]
        # per pad, with window > 1: [sample index of the newest frame, frames stored | W*k ring of frames]
        self._ring = ([self.DeclareDiscreteState(np.concatenate([[-1.0, 0.0], np.zeros(self._w * k)]))
                       for k in self._sizes] if self._w > 1 else [])
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), start, self._calibrate)

        deps = ({self.input_port_ticket(p.get_index()) for p in self._inputs}
                | {self.input_port_ticket(self._index_in.get_index()), self.xd_ticket()})
        if not indexed:
            deps.add(self.time_ticket())  # frames are told apart by the time
        # one evaluation of the frame serves every output and the periodic update at the same
        # instant (the update used to evaluate it again: ~4 % of the closed loop)
        self._frame = self.DeclareCacheEntry("frame evaluation", ValueProducer(
            allocate=lambda: AbstractValue.Make(object()),
            calc=lambda context, value: value.set_value(self._evaluate_now(context))), deps)
        n = len(self._names)
        self.DeclareAbstractOutputPort("haptic", lambda: abstract_port_model(HapticReading()), self._calc_haptic,
                                       prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("contact", 1, self._calc_contact, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("pad_contact", n, self._calc_pad_contact, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("fired_pad", 1, self._calc_fired_pad, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("distances", n, self._calc_distances, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("likelihoods", 2, self._calc_likelihoods, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("thresholds", n, self._calc_thresholds, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("calibrated", 1, self._calc_calibrated, prerequisites_of_calc={self.xd_ticket()})

    @property
    def pad_names(self) -> tuple[str, ...]:
        return self._names

    # --- calibration -----------------------------------------------------------
    def _calibrate(self, context, discrete_state):
        meta = context.get_discrete_state(self._meta).get_value()
        count, done = int(meta[0]), meta[1] > 0
        if done:
            # the input now is the frame the outputs have been reporting since the last event
            ok, d, phi, lo, le = self._evaluate(context)
            index = self._sample_index(context)
            run = self._run_length(context, ok, d, phi, index)
            n_contacts = meta[4]
            if run >= self._m > meta[2]:
                # a contact is confirmed by this frame: latch it until the next one
                i = int(np.argmax(lo - le))
                n_contacts += 1
                discrete_state.set_value(self._latch, np.concatenate(
                    [[index, index * self._period, i, lo[i], le[i]], *self._contact_point(context, i)]))
            discrete_state.set_value(self._meta, [count, 1.0, run, index, n_contacts])
            self._push_frames(context, discrete_state, index)
            return
        for port, idx, k in zip(self._inputs, self._pad_state, self._sizes):
            s = discrete_state.get_mutable_value(idx)
            s[count * k : (count + 1) * k] = port.Eval(context)
        count += 1
        if count == self._n_cal:
            for idx, k in zip(self._pad_state, self._sizes):
                s = discrete_state.get_mutable_value(idx)
                frames = s[: self._n_cal * k].reshape(self._n_cal, k)
                prof = NoiseProfile.fit(frames, self._cfg)
                o = self._n_cal * k
                s[o : o + k] = prof.mean
                s[o + k : o + k + k * k] = prof.chol.ravel()
                s[-2] = profile_threshold(prof, self._cfg)
                s[-1] = prof.shrinkage
        discrete_state.set_value(self._meta, [count, 1.0 if count == self._n_cal else 0.0, 0.0,
                                              self._sample_index(context), 0.0])

    def profiles(self, context) -> list[NoiseProfile] | None:
        """The fitted noise profiles, or None before calibration completes."""
        if context.get_discrete_state(self._meta).get_value()[1] <= 0:
            return None
        out = []
        for idx, k in zip(self._pad_state, self._sizes):
            s = context.get_discrete_state(idx).get_value()
            o = self._n_cal * k
            out.append(NoiseProfile.from_cholesky(s[o : o + k], s[o + k : o + k + k * k], self._n_cal, s[-1]))
        return out

    # --- the windowed test ------------------------------------------------------
    def _push_frames(self, context, discrete_state, index: float):
        """Stores the input frames, of sample ``index``, in the rings (once per sample index)."""
        for port, ring, k in zip(self._inputs, self._ring, self._sizes):
            r = discrete_state.get_mutable_value(ring)
            if r[0] == index:
                continue
            n = int(r[1])
            r[2 + (n % self._w) * k: 2 + (n % self._w + 1) * k] = port.Eval(context)
            r[0], r[1] = index, n + 1

    def _window_mean(self, context, pad: int, index: float, h: np.ndarray):
        """Mean of the last W frames ending with the input frame ``h`` (sample ``index``), or
        None while fewer were seen."""
        k, r = self._sizes[pad], context.get_discrete_state(self._ring[pad]).get_value()
        n = int(r[1])
        stored = r[2:].reshape(self._w, k)
        if r[0] == index:     # the input frame is the newest stored one
            return stored.mean(axis=0) if n >= self._w else None
        if n < self._w - 1:
            return None
        older = [(n - 1 - j) % self._w for j in range(self._w - 1)]
        return (stored[older].sum(axis=0) + h) / self._w

    def _thresholds(self, context) -> np.ndarray:
        return np.array([context.get_discrete_state(idx).get_value()[-2] for idx in self._pad_state])

    # --- per-frame evaluation ----------------------------------------------------
    def _evaluate(self, context):
        """(calibrated, d (n,), phi (n,), log P(h|occ) (n,), log P(h|emp) (n,)) of the input
        frame, cached (read-only arrays)."""
        return self._frame.Eval(context)

    def _evaluate_now(self, context):
        # once per frame (the cache entry above), ~900 times a simulated second for the two
        # detectors: each port and state is read once
        n = len(self._names)
        if context.get_discrete_state(self._meta).get_value()[1] <= 0:
            z = np.zeros(n)
            return False, z, z, z, z
        d, phi = np.empty(n), np.empty(n)
        index = self._sample_index(context) if self._w > 1 else None
        for i, (port, idx, k) in enumerate(zip(self._inputs, self._pad_state, self._sizes)):
            s = context.get_discrete_state(idx).get_value()
            o = self._n_cal * k
            mu, chol = s[o : o + k], s[o + k : o + k + k * k].reshape(k, k)
            h = port.Eval(context)
            d[i] = mahalanobis_one(h, mu, chol)
            phi[i] = s[-2]
            mean = self._window_mean(context, i, index, h) if self._w > 1 else None
            if mean is not None:
                d[i] = max(d[i], np.sqrt(self._w) * mahalanobis_one(mean, mu, chol))
        lo, le = log_likelihoods(d, phi, self._cfg)
        out = (d, phi, np.array(lo, dtype=float), np.array(le, dtype=float))
        for a in out:
            a.setflags(write=False)
        return (True, *out)

    def _sample_index(self, context) -> float:
        """Sample index of the frame on the inputs: the sampler's when
        ``sample_index`` is connected, else the time in periods."""
        if self._index_in.HasValue(context):
            return float(self._index_in.Eval(context)[0])
        if self._indexed:
            raise ScenexError(f"{self.get_name()}: indexed=True needs its sample_index input connected")
        return float(round(context.get_time() / self._period))

    def _run_length(self, context, ok, d, phi, index: float | None = None) -> float:
        """Consecutive exceeding frames ending with the current input frame, of sample
        ``index`` (default the input's; frames told apart by their sample index: the
        sampler and this system may tick at the same instant or one after the other)."""
        if not (ok and np.any(d > phi)):
            return 0.0
        meta = context.get_discrete_state(self._meta).get_value()
        counted = (self._sample_index(context) if index is None else index) == meta[3]
        return float(meta[2] if counted else meta[2] + 1.0)

    def _contact_point(self, context, pad: int) -> tuple[np.ndarray, np.ndarray]:
        """World point (m) of the fired taxels' centroid on ``pad`` and the pad's outward
        normal there (unit, world); NaN if unknown."""
        unknown = (np.full(3, np.nan), np.full(3, np.nan))
        if self._pad_frames is None or self._pad_grids is None or not self._poses_in.HasValue(context):
            return unknown
        profile = self.profiles(context)[pad]
        std = np.sqrt(np.sum(profile.chol ** 2, axis=1))
        xy = fired_centroid(self._inputs[pad].Eval(context), profile.mean, std, self._pad_grids[pad])
        if xy is None:
            return unknown
        body_index, X_BP = self._pad_frames[pad]
        X_WP = self._poses_in.Eval(context)[int(body_index)] @ X_BP
        return np.asarray(X_WP @ np.array([xy[0], xy[1], 0.0])), X_WP.rotation().matrix()[:, 2].copy()

    def last_touch(self, context) -> TouchEvent:
        """The latest confirmed contact held in ``context``."""
        meta = context.get_discrete_state(self._meta).get_value()
        x = context.get_discrete_state(self._latch).get_value().tolist()
        return TouchEvent(int(meta[4]), int(x[0]), x[1], int(x[2]), x[3], x[4], tuple(x[5:8]), tuple(x[8:11]))

    def _confirmed(self, context, ok, d, phi, index: float | None = None) -> bool:
        """Some pad exceeds phi now and in the min_consecutive - 1 frames before."""
        return bool(ok and self._run_length(context, ok, d, phi, index) >= self._m)

    def _verdict(self, context, index: float | None = None):
        """(calibrated, contact, deciding pad, log P(h|occ), log P(h|emp)) of the current frame
        (of sample ``index``, default the input's)."""
        ok, d, phi, lo, le = self._evaluate(context)
        if not ok:
            return False, False, -1, 0.0, 0.0
        i = int(np.argmax(lo - le))
        confirmed = self._confirmed(context, ok, d, phi, index)
        if not confirmed and np.any(d > phi):
            return True, False, -1, float(le[i]), float(le[i])  # an unconfirmed outlier: no evidence
        return True, confirmed, (i if confirmed else -1), float(lo[i]), float(le[i])

    def _calc_haptic(self, context, output):
        index = self._sample_index(context)
        ok, contact, pad, lo, le = self._verdict(context, index)
        output.set_value(HapticReading(calibrated=ok, contact=contact, log_p_occ=lo, log_p_emp=le,
                                       frame=int(index), pad=pad, last_touch=self.last_touch(context)))

    def _calc_contact(self, context, output):
        ok, d, phi, _, _ = self._evaluate(context)
        output.SetAtIndex(0, float(self._confirmed(context, ok, d, phi)))

    def _calc_pad_contact(self, context, output):
        ok, d, phi, _, _ = self._evaluate(context)
        output.SetFromVector((d > phi).astype(float) if ok else np.zeros(len(d)))

    def _calc_fired_pad(self, context, output):
        ok, d, phi, lo, le = self._evaluate(context)
        output.SetAtIndex(0, float(np.argmax(lo - le)) if self._confirmed(context, ok, d, phi) else -1.0)

    def _calc_distances(self, context, output):
        output.SetFromVector(self._evaluate(context)[1])

    def _calc_likelihoods(self, context, output):
        ok, _, _, lo, le = self._verdict(context)
        output.SetFromVector(np.exp([lo, le]) if ok else [1.0, 1.0])

    def _calc_thresholds(self, context, output):
        output.SetFromVector(self._thresholds(context))

    def _calc_calibrated(self, context, output):
        output.SetAtIndex(0, float(context.get_discrete_state(self._meta).get_value()[1] > 0))
