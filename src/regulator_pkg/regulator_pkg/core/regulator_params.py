"""Parameters of the output regulator core: ``RegulatorParams`` and the mode presets.

Symbols (paper section III): N_r, N_c, N_h of eq. (17) (``RegulatorParams.exosystem``); the observer of
eq. (43); the control law of eq. (42) with K_1 = -omega_n^2 M(0), K_2 = -2 zeta omega_n M(0).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter

from .exosystem import ExosystemParams
from .internal_model import INTERNAL_MODELS

#: Observer gain designs (``observer_design``): steady-state discrete Kalman or modal pole placement.
OBSERVER_DESIGNS = ('kalman', 'modal')
#: Engagement policies (``engagement``, ``frequency_selection``): on data-supported estimates only,
#: or from the first sample on the configured initial frequencies (paper mode).
ENGAGEMENTS = ('auto', 'observer', 'data', 'initial')
#: Engagement 'data': the configured frequencies can be confirmed after this many seconds of samples.
HINT_CONFIRMATION_S = 2.0
#: Engagement 'auto': sensor intervals above this [s] (below 80 Hz) engage the drift observer.
AUTO_OBSERVER_INTERVAL = 0.0125

#: The exosystem's model orders as ``RegulatorParams`` fields (N_r, N_c, N_h of eq. 17).
ORDER_FIELDS = ('n_respiratory', 'n_cardiac', 'n_coupled', 'n_cardiac_without_breathing')
#: Paper mode (section IV: "the heart motion model consists of seven harmonics").
PAPER_ORDERS = {'n_respiratory': 2, 'n_cardiac': 3, 'n_coupled': 1, 'n_cardiac_without_breathing': 0}
PAPER_EXOSYSTEM = ExosystemParams(**PAPER_ORDERS)
_EXOSYSTEM_DEFAULTS = ExosystemParams()
#: Default mode: without breathing the cardiac harmonics go up to 10 w_c (the Nyquist exclusion
#: takes out what the sensor cannot hold). On the recorded phantom at 100 Hz 0.064 against 0.155 mm
#: with 6 (src/regulator_pkg/README.md, "Hearts without breathing").
DEFAULT_CARDIAC_WITHOUT_BREATHING = 10


@dataclass(frozen=True)
class RegulatorParams:
    """All settings of the output regulator core (SI units); each field is also a ROS parameter
    of the ``output_regulator`` node (description, units and range in its metadata).

    Attributes:
        n_respiratory, n_cardiac, n_coupled, n_cardiac_without_breathing, min_separation: harmonic
            content of eq. (17), as ``exosystem`` (``ExosystemParams``) returns it.
        internal_model: 'exact' (eqs. 34-41) or 'linearised' (joint-space oscillators).
        observer_design: 'kalman' (steady-state discrete-time Kalman filter for the measured
            sensor interval, ``observer_design``) or 'modal' (every pole shifted left by the decay
            rate, ``exosystem.observer_gain``; paper mode).
        engagement: 'auto' ('data' until the sensor interval is known, then, for a
            sensor slower than 1 / AUTO_OBSERVER_INTERVAL = 80 Hz, the drift observer engaged with
            the blend, as 'observer'; without the drift oscillator 'auto' is 'data'; since the
            follower extrapolates at slow sensors, 'data' is better there: video 0.567 against
            0.820 mm and a supervisor event),
            'observer' (Kalman design with the drift oscillator: the observer drives the
            robot from the first sample; until an estimate supports w_c it holds the constant and
            the drift alone -- a Kalman POI follower designed for the sensor interval -- and the
            harmonics join, from the prior variance, on data-supported frequencies: cardiac ones
            first, the respiratory and coupled ones once w_r is claimed), 'data' (the robot
            follows a damped copy of the measured POI until an
            estimate supports w_c, then the model; the model never runs on a w_r or w_c the
            estimator has not fitted once the first estimate arrived) or 'initial' (the model
            drives the robot from the first sample on initial_w_r / initial_w_c; paper mode).
            See ``frequency_selection`` and ``engagement``.
        initial_w_r, initial_w_c: frequencies [rad/s] used until the first usable estimate
            (section IV.A: 2.146 and 12.591 rad/s); with engagement 'data' only a hint: the
            observer runs on them (Kalman, Nyquist-checked) but the robot does not follow it.
        observer_decay_rate: the observer's speed [1/s] (after the start-up ramp): modal, every
            pole shifted left by this; kalman, the process-to-measurement noise ratio that gives
            an isolated harmonic (or the constant) this estimation bandwidth.
        observer_frequency_exponent: kalman: p in the bandwidth d (Omega_i / 1 Hz)^p of harmonic
            i (``observer_design.process_noise``); 0 = the same for all.
        drift_decay_rate, drift_breathing_decay_rate, drift_frequency: Kalman design only: one
            more oscillator, at drift_frequency [rad/s], driven in its velocity only (nearly an
            integrated random walk, ``observer_design.process_noise``), follows the slow motion the
            harmonics do not hold -- the breathing before the estimator claims w_r (cardiac-only
            estimates), no breathing at all, slow trends -- as a critically damped second-order
            loop of natural frequency drift_decay_rate [1/s] (drift_breathing_decay_rate once the
            respiratory harmonics run). drift_decay_rate 0: no drift oscillator.
        hint_confirmation_ratio: engagement 'data': before the first estimate the observer runs
            on the configured frequencies; once, over at least HINT_CONFIRMATION_S of samples, its
            one-sample prediction misses (RMS, weighted over 0.5 s) are below this fraction of the
            POI follower's, the data confirm them and the regulator engages on them (w_r then
            stays until the estimator claims its own); only with a sensor at 80 Hz or faster
            (AUTO_OBSERVER_INTERVAL: below, a 25 Hz case confirmed early and needed the
            supervisor). 0 (default) = only estimates engage: the test is not selective (a
            wrong hint was "confirmed" on a noise-free heart, 0.036 against 0.061 mm, because
            the drift alone out-predicts the follower), measured as an option only.
        hint_w_c_tolerance: engagement 'data': when an estimate fits w_c (no w_r yet) within
            this fraction of initial_w_c, the configured frequencies are confirmed by the data:
            the regulator engages with the respiratory and coupled oscillators on initial_w_r
            (until the estimator claims its own w_r) instead of the drift oscillator alone.
            Selective by construction: a hint whose w_c the data do not fit is never used.
            0 = off.
        hint_decay_rate, hint_settling_time: once the hint is confirmed (``hint_w_c_tolerance``),
            the observer's decay rate ramps (quintic) from the current one to hint_decay_rate
            over hint_settling_time: the data fit the configured heart, so the observer can
            average longer (less torque noise). 0 = unchanged.
        hold_decay_rate: engagement 'data', before the first usable estimate: natural frequency
            [1/s] of the critically damped follower of the measured POI the robot tracks
            (``engagement.HoldFollower``, sampled so that its error decays as exp(-d T) per
            sensor interval T, at any rate; below hold_extrapolation_max_rate the extrapolating
            blend instead).
        nyquist_margin: oscillators at or above this fraction of the sensor's Nyquist frequency
            pi / T are left out (counted); T = the median interval of the recent samples.
        wide_nyquist_margin, margin_selection_ratio, margin_selection_dwell: the wide model
            (oscillators up to wide_nyquist_margin of Nyquist; while no respiratory harmonic runs,
            the cardiac harmonics of a heart without breathing too) is chosen by the samples: while
            it would run other oscillators (only below about 30 Hz: faster, the modelled
            harmonics are below nyquist_margin anyway) a copy of the engaged observer runs with
            the other model, and takes over once its RMS one-sample miss stays below
            margin_selection_ratio x the observer's for margin_selection_dwell [s], or at once at
            an engagement whose replayed samples it predicted that much better
            (``margin_selection``). A harmonic near Nyquist is worth modelling only if the beat
            repeats (the recorded phantom: 7th-8th harmonics of its sharp beat); on a heart whose
            rate wanders it dephases between samples. 0 (paper mode) = off.
        breathing_harmonics_min_rate: with the drift oscillator (``has_drift``), a sensor slower
            than this [Hz] leaves the respiratory and coupled harmonics out once w_r is claimed
            (counted, ``respiratory_exclusions``): the drift follows the breathing from the
            samples, as it does before the claim. At 25-30 Hz their join cost more than they
            predict (src/regulator_pkg/README.md, "Slow sensors"); 0 = use them at any rate.
        previous_cycle_weight, previous_cycle_max_rate, previous_cycle_smoothing_s: once engaged,
            a sensor slower than previous_cycle_max_rate [Hz] has the reference (joint motion and
            POI estimate) the weighted mean of the internal model's and the heart's previous cycle
            (``previous_cycle_blend``: the MPC's predictor, its past cycle smoothed over
            previous_cycle_smoothing_s [s]), weight previous_cycle_weight on the latter: at 25-60 Hz
            the two predictions err differently and their mean predicts the next samples better
            than either (docs/architecture.md, "Two predictions at slow sensors"). 0 (paper mode) = off.
        observer_prior_variance: kalman: when oscillators join (engagement, breathing found), the
            gain starts from this prior variance of their states (in units of the measurement
            noise variance) and follows the Riccati recursion down to the steady state
            (``observer_design.TransientKalman``): a fast, optimal start.
        adaptive_bandwidth_max, adaptive_bandwidth_ratio, adaptive_min_rate, adaptive_time_constant,
            adaptive_relax_time: Kalman only (``adaptive_bandwidth``), sensors at adaptive_min_rate
            [Hz] or faster (at 25-60 Hz it cost accuracy and a supervisor event): while the observer's
            one-sample misses are correlated from sample to sample (motion the model does not
            follow), its process noise is raised by s^2, s = sqrt(correlated / white power /
            adaptive_bandwidth_ratio) within [1, adaptive_bandwidth_max] (checked), powers averaged
            over adaptive_time_constant [s], s relaxing over adaptive_relax_time [s]. 1 = off;
            default s_max 8 at ratio 0.2 (docs/architecture.md, "Adaptive observer bandwidth").
        max_innovation: a sample this far [m] from the observer's estimate is skipped as an
            outlier (counted ``outlier_samples``; the POI follower never sees it either); a second
            one in a row (or an observer state outside the workspace, which no correction can
            bring back) restarts the observer from the sample (counted ``observer_resets``);
            engagement 'data' then follows the POI again until the next usable estimate.
        max_noise_gain: a design is used only if its sampled error map contracts (spectral
            radius < 1) and white measurement noise reaches the position estimate amplified at
            most this much (RMS ratio); else the decay rate is halved (counted), at last the
            constant alone.
        observer_initial_decay_rate: the decay rate at the first heart sample [1/s]; it ramps
            (quintic) to ``observer_decay_rate`` over ``observer_settling_time``: a fast start,
            then a slow observer that passes less noise.
        observer_settling_time: length of that ramp [s] (0 = constant ``observer_decay_rate``).
        feedback_natural_frequency: omega_n [rad/s] of K_1 = -omega_n^2 M(0).
        feedback_damping_ratio: zeta of K_2 = -2 zeta omega_n M(0).
        control_rate: control rate [Hz] (for the command lead); the node's ``control_rate``.
        command_lead_periods: the internal model is evaluated this many control periods after
            t_k (0.5 = middle of the zero-order-held torque interval).
        soft_start_duration: length [s] of the reference blend after the first heart sample.
        engagement_blend_duration: engagement 'data': when the oscillators engage, the reference
            is blended again (quintic) from the robot's configuration to the model over this [s],
            so the observer's fast start-up transient never reaches the torque.
        engagement_blend_min_samples: the blend lasts at least this many sensor intervals (0.2 s
            at 25 Hz). 30 intervals and 0.5 s until the replayed Kalman start (a 30 Hz observer
            that had seen only the 15 samples since the estimate, after 0.5 s, took apnoea out of
            the envelope), 15 and 0.5 s until the margin selection: with the model converged at
            engagement a shorter blend is better at 25-30 Hz (src/regulator_pkg/README.md).
        engagement_replay_samples: engagement 'data': the Kalman start is replayed over the
            last this to twice this many samples (``engagement_replay``): a copy of the observer
            every this many samples before engagement; at engagement the estimate is applied to
            the oldest copy and the samples since are fed again, so the harmonics have converged
            when the robot starts to use them (25 Hz model heart: POI estimate 0.019 mm RMS over
            the first 0.5 s against 0.469 without). 0 = off (the Kalman start from engagement).
        hold_extrapolation_gain, hold_extrapolation_max_rate: with a sensor slower than
            hold_extrapolation_max_rate [Hz], the POI follower's low-pass is replaced by a
            quintic blend, over about one interval,
            to the line through each sample with this gain x its measured slope
            (``engagement.HoldFollower``); 0 = off.
        max_correction_interval: the observer error of a sample is held at most this long [s]
            (during a sensor dropout the internal model runs free instead of being pushed on).
        w_r_range, w_c_range: plausible frequency ranges [rad/s]; estimates outside are rejected.
    """

    n_respiratory: int = parameter(
        _EXOSYSTEM_DEFAULTS.n_respiratory, 'N_r: respiratory harmonics i w_r (eqs. 2, 17).', low=0, high=50
    )
    n_cardiac: int = parameter(_EXOSYSTEM_DEFAULTS.n_cardiac, 'N_c: cardiac harmonics j w_c.', low=0, high=50)
    n_coupled: int = parameter(
        _EXOSYSTEM_DEFAULTS.n_coupled, 'N_h: coupled pairs m w_c -+ w_r.', low=0, high=50
    )
    n_cardiac_without_breathing: int = parameter(
        DEFAULT_CARDIAC_WITHOUT_BREATHING,
        'Cardiac harmonics j w_c while the estimator reports no breathing (at most n_cardiac: no more)',
        low=0,
        high=50,
    )
    min_separation: float = parameter(
        _EXOSYSTEM_DEFAULTS.min_separation,
        'Oscillators closer than this are merged',
        units='rad/s',
        low=1e-6,
        high=10.0,
    )
    internal_model: str = parameter(
        'exact',
        'Joint-space internal model (eqs. 34-41 or linearised).',
        choices=INTERNAL_MODELS,
    )
    observer_design: str = parameter(
        'kalman', 'Observer gain: discrete Kalman filter or modal pole placement', choices=OBSERVER_DESIGNS
    )
    engagement: str = parameter(
        'data', 'Engage on data-supported frequencies or on the initial ones', choices=ENGAGEMENTS
    )
    initial_w_r: float = parameter(
        2.146, 'w_r used before the first usable estimate', units='rad/s', low=0.01, high=100.0
    )
    initial_w_c: float = parameter(
        12.591, 'w_c used before the first usable estimate', units='rad/s', low=0.01, high=200.0
    )
    observer_decay_rate: float = parameter(
        5.0,
        'Observer speed: modal pole shift, or Kalman bandwidth (eq. 43)',
        units='1/s',
        low=1e-3,
        high=600.0,
    )
    observer_frequency_exponent: float = parameter(
        0.0, 'Kalman: a harmonic at Omega gets bandwidth decay x (Omega / 1 Hz)^this', low=0.0, high=2.0
    )
    hold_decay_rate: float = parameter(
        200.0, 'Before engagement: natural frequency of the POI follower', units='1/s', low=1e-3, high=1e4
    )
    hold_slope_decay_rate: float = parameter(
        150.0,
        'POI follower: bandwidth of the low-pass on the measured velocity it feeds forward (0 = raw)',
        units='1/s',
        low=0.0,
        high=1e4,
    )
    hold_max_acceleration: float = parameter(
        16.0,
        'POI follower: largest commanded acceleration per axis, and its braking in a gap in the data (0 = no limit)',
        units='m/s^2',
        low=0.0,
        high=1e4,
    )
    hold_extrapolation_gain: float = parameter(
        0.5,
        'POI follower, slow sensors: each sample blends to the line with this x the measured slope (0 = off)',
        low=0.0,
        high=2.0,
    )
    hold_extrapolation_max_rate: float = parameter(
        80.0,
        'POI follower: sensors slower than this get the extrapolating blend instead of the low-pass',
        units='Hz',
        low=0.0,
        high=1e4,
    )
    drift_decay_rate: float = parameter(
        20.0,
        'Kalman: bandwidth of the drift oscillator while no breathing is modelled (0 = no drift)',
        units='1/s',
        low=0.0,
        high=600.0,
    )
    drift_breathing_decay_rate: float = parameter(
        20.0,
        'Kalman: bandwidth of the drift oscillator once the respiratory harmonics run',
        units='1/s',
        low=1e-3,
        high=600.0,
    )
    hint_confirmation_ratio: float = parameter(
        0.0,
        "Engagement 'data': engage on the configured frequencies once the observer predicts the "
        'samples this much better (RMS) than the POI follower (0 = never)',
        low=0.0,
        high=1.0,
    )
    hint_w_c_tolerance: float = parameter(
        0.01,
        "Engagement 'data': a first fitted w_c within this fraction of initial_w_c confirms the "
        'configured w_r until the estimator claims its own (0 = never)',
        low=0.0,
        high=0.5,
    )
    hint_decay_rate: float = parameter(
        1.5,
        'Once the hint is confirmed: the observer decay rate ramps to this (0 = unchanged)',
        units='1/s',
        low=0.0,
        high=600.0,
    )
    hint_settling_time: float = parameter(
        3.0, 'Length of that ramp (quintic)', units='s', low=0.01, high=600.0
    )
    drift_acquisition_decay_rate: float = parameter(
        60.0,
        "Engagement 'observer'/'auto': the drift's bandwidth before w_c is known (the POI follower)",
        units='1/s',
        low=1e-3,
        high=1e4,
    )
    drift_frequency: float = parameter(
        0.05,
        'Kalman: frequency of the drift oscillator (well below its bandwidth)',
        units='rad/s',
        low=0.01,
        high=10.0,
    )
    breathing_harmonics_min_rate: float = parameter(
        50.0,
        'Kalman with the drift oscillator: sensors slower than this follow the breathing with the '
        'drift alone (respiratory and coupled harmonics left out, counted); 0 = at any rate',
        units='Hz',
        low=0.0,
        high=1e4,
    )
    nyquist_margin: float = parameter(
        0.8, 'Oscillators above this fraction of the Nyquist frequency are left out', low=0.05, high=0.99
    )
    wide_nyquist_margin: float = parameter(
        0.97,
        'nyquist_margin of the wide model (margin_selection_ratio); at least nyquist_margin',
        low=0.05,
        high=0.99,
    )
    margin_selection_ratio: float = parameter(
        0.9,
        'Engaged, while the two Nyquist margins run different oscillators: a copy of the observer '
        'with the other margin takes over once its RMS one-sample miss stays below this x the '
        "observer's (margin_selection_dwell); 0 = off",
        low=0.0,
        high=1.0,
    )
    margin_selection_dwell: float = parameter(
        0.5,
        'How long the other margin must predict the samples better before it takes over',
        units='s',
        low=0.0,
        high=60.0,
    )
    previous_cycle_weight: float = parameter(
        0.5,
        'Sensors slower than previous_cycle_max_rate: the share of the previous heart cycle (the '
        "MPC's predictor) in the reference, the internal model's is 1 - this; 0 = off (paper mode)",
        low=0.0,
        high=1.0,
    )
    previous_cycle_max_rate: float = parameter(
        80.0,
        'The previous cycle enters the reference only for sensors slower than this',
        units='Hz',
        low=0.0,
        high=1e4,
    )
    previous_cycle_smoothing_s: float = parameter(
        0.035,
        "Centred moving average of the previous cycle (as the MPC's tuned predictor)",
        units='s',
        low=0.0,
        high=1.0,
    )
    observer_prior_variance: float = parameter(
        100.0,
        'Kalman: prior variance of a joining harmonic, in measurement-noise variances',
        low=1.0,
        high=1e3,
    )
    adaptive_bandwidth_max: float = parameter(
        8.0,
        'Kalman: the process noise rises up to this factor squared while the innovations are '
        'correlated (adaptive bandwidth; 1 = off)',
        low=1.0,
        high=10.0,
    )
    adaptive_bandwidth_ratio: float = parameter(
        0.2,
        'Adaptive bandwidth: the factor is sqrt(correlated / white innovation power / this)',
        low=1e-3,
        high=1e3,
    )
    adaptive_min_rate: float = parameter(
        50.0,
        'Adaptive bandwidth: only with a sensor at least this fast (slower ones keep the design)',
        units='Hz',
        low=1.0,
        high=1e4,
    )
    adaptive_time_constant: float = parameter(
        0.05, 'Adaptive bandwidth: averaging time of the innovation powers', units='s', low=1e-3, high=10.0
    )
    adaptive_relax_time: float = parameter(
        0.3,
        'Adaptive bandwidth: time constant of the return toward the design',
        units='s',
        low=1e-3,
        high=60.0,
    )
    max_innovation: float = parameter(
        0.01, 'An observer this far from a sample is restarted from it', units='m', low=1e-4, high=1.0
    )
    max_noise_gain: float = parameter(
        10.0, 'Largest accepted noise gain of an observer design', low=0.01, high=1e6
    )
    observer_initial_decay_rate: float = parameter(
        5.0,
        'Decay rate at the first sample, ramping to observer_decay_rate',
        units='1/s',
        low=1e-3,
        high=600.0,
    )
    observer_settling_time: float = parameter(
        0.0, 'Length of that ramp (0 = constant observer_decay_rate)', units='s', low=0.0, high=600.0
    )
    feedback_natural_frequency: float = parameter(
        150.0, 'omega_n of K1 = -omega_n^2 M(0) (eq. 42)', units='rad/s', low=1e-3, high=2000.0
    )
    feedback_damping_ratio: float = parameter(1.0, 'zeta of K2 = -2 zeta omega_n M(0).', low=1e-3, high=10.0)
    control_rate: float = 1000.0
    command_lead_periods: float = parameter(
        0.5, 'Feedforward evaluated this many control periods after t_k.', low=0.0, high=10.0
    )
    soft_start_duration: float = parameter(
        1.0, 'Reference blend after the first sample', units='s', low=0.0, high=60.0
    )
    engagement_blend_duration: float = parameter(
        0.5, 'Engagement: reference blend from the robot pose to the model', units='s', low=0.0, high=60.0
    )
    engagement_blend_min_samples: int = parameter(
        5, 'Engagement: the blend lasts at least this many sensor intervals', low=0, high=100000
    )
    engagement_replay_samples: int = parameter(
        32,
        "Engagement 'data': the Kalman start is replayed over the last this to twice this many "
        'samples (a copy of the observer every this many before engagement); 0 = off',
        low=0,
        high=1000,
    )
    max_correction_interval: float = parameter(
        0.02, "Longest time a sample's observer error is held", units='s', low=1e-4, high=10.0
    )
    w_r_range: tuple[float, float] = parameter(
        (0.2, 6.0), 'Plausible w_r (low, high); estimates outside are rejected', units='rad/s'
    )
    w_c_range: tuple[float, float] = parameter(
        (2.0, 40.0), 'Plausible w_c (low, high); estimates outside are rejected', units='rad/s'
    )

    def __post_init__(self) -> None:
        try:
            ExosystemParams(**{name: getattr(self, name) for name in (*ORDER_FIELDS, 'min_separation')})
        except ValueError as exc:
            raise ValueError(str(exc).replace('ExosystemParams.', 'RegulatorParams.')) from None
        for name, choices in (('observer_design', OBSERVER_DESIGNS), ('engagement', ENGAGEMENTS)):
            if getattr(self, name) not in choices:
                raise ValueError(
                    f'RegulatorParams.{name} must be one of {choices}, got {getattr(self, name)!r}'
                )
        if self.engagement == 'observer' and not self.has_drift:
            raise ValueError(
                f'RegulatorParams.engagement {self.engagement!r} needs the drift oscillator (observer_design '
                f"'kalman' and drift_decay_rate > 0), got {self.observer_design!r} / {self.drift_decay_rate!r}"
            )
        if self.internal_model not in INTERNAL_MODELS:
            raise ValueError(
                f'RegulatorParams.internal_model must be one of {INTERNAL_MODELS}, got {self.internal_model!r}'
            )
        positive = (
            'observer_decay_rate',
            'observer_initial_decay_rate',
            'feedback_natural_frequency',
            'feedback_damping_ratio',
            'control_rate',
            'max_correction_interval',
            'hold_decay_rate',
            'nyquist_margin',
            'max_noise_gain',
            'observer_prior_variance',
            'max_innovation',
            'drift_breathing_decay_rate',
            'drift_acquisition_decay_rate',
            'drift_frequency',
            'adaptive_bandwidth_max',
            'adaptive_bandwidth_ratio',
            'adaptive_min_rate',
            'adaptive_time_constant',
            'adaptive_relax_time',
        )
        for name in positive:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'RegulatorParams.{name} must be positive, got {getattr(self, name)!r}')
            object.__setattr__(self, name, value)
        for name in (
            'command_lead_periods',
            'soft_start_duration',
            'observer_settling_time',
            'engagement_blend_duration',
            'drift_decay_rate',
            'breathing_harmonics_min_rate',
            'hint_confirmation_ratio',
            'hint_w_c_tolerance',
            'hint_decay_rate',
            'hold_max_acceleration',
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'RegulatorParams.{name} must be non-negative, got {getattr(self, name)!r}')
            object.__setattr__(self, name, value)
        for name in ('w_r_range', 'w_c_range'):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise ValueError(
                    f'RegulatorParams.{name} must be (low, high) with 0 < low < high, got '
                    f'{getattr(self, name)!r}'
                )
            object.__setattr__(self, name, (lo, hi))
        if not self.frequencies_plausible(self.initial_w_r, self.initial_w_c):
            raise ValueError(
                f'RegulatorParams.initial_w_r={self.initial_w_r!r} / initial_w_c={self.initial_w_c!r} must be '
                f'finite, within w_r_range {self.w_r_range} / w_c_range {self.w_c_range}, with w_c > w_r'
            )
        check_parameters(self)
        if self.wide_nyquist_margin < self.nyquist_margin:
            raise ValueError(
                f'RegulatorParams.wide_nyquist_margin={self.wide_nyquist_margin!r} must be at least '
                f'nyquist_margin={self.nyquist_margin!r} (the wide model never narrows the margin)'
            )

    @property
    def exosystem(self) -> ExosystemParams:
        """The harmonic content (N_r, N_c, N_h, merge distance) of eq. (17)."""
        return ExosystemParams(
            n_respiratory=self.n_respiratory,
            n_cardiac=self.n_cardiac,
            n_coupled=self.n_coupled,
            n_cardiac_without_breathing=self.n_cardiac_without_breathing,
            min_separation=self.min_separation,
        )

    def frequencies_plausible(self, w_r: float, w_c: float) -> bool:
        return (
            math.isfinite(w_r)
            and math.isfinite(w_c)
            and self.w_r_range[0] <= w_r <= self.w_r_range[1]
            and self.w_c_range[0] <= w_c <= self.w_c_range[1]
            and w_c > w_r
        )

    @property
    def has_drift(self) -> bool:
        """True when the observer carries the drift oscillator (Kalman design, drift_decay_rate > 0)."""
        return self.observer_design == 'kalman' and self.drift_decay_rate > 0.0

    @property
    def n_oscillators(self) -> int:
        """Oscillators of the observer: the harmonics of eq. (17), plus the drift if any."""
        return self.exosystem.n_harmonics + int(self.has_drift)

    @property
    def command_lead(self) -> float:
        """Time [s] after t_k at which the internal model is evaluated for the torque."""
        return self.command_lead_periods / self.control_rate


__all__ = [
    'AUTO_OBSERVER_INTERVAL',
    'DEFAULT_CARDIAC_WITHOUT_BREATHING',
    'ENGAGEMENTS',
    'HINT_CONFIRMATION_S',
    'OBSERVER_DESIGNS',
    'ORDER_FIELDS',
    'PAPER_EXOSYSTEM',
    'PAPER_ORDERS',
    'RegulatorParams',
]
