"""The ``lipcal fit`` pipeline: video -> tracks -> rate -> gestures -> identification -> posterior -> profile.

Stages:

1. :func:`lipcal.tracking.track.track_video`: the six lip points, head-compensated lip
   displacements in pixels;
2. :func:`lipcal.rate.measure_rate`: utterances and their rates (from the audio,
   or the transcript aligned to it);
3. pixels to millimetres (:func:`lipcal.scale.pixel_scale`: given, or from the
   rest mouth width), then :func:`lipcal.gestures.fit_lips` (the lower lip, then
   the upper lip with the lower lip's change times), frames where the lips touch
   censored; gestures assigned to utterances;
4. utterances grouped by rate (a new group where the rate jumps by more than
   12%); the gestures' onsets are the target switch times of the trajectories
   (runs of frames inside the group's utterances, contact frames masked);
   per group and region :class:`lipcal.identify.LipDynamicsIdentifier`
   (pooled step-response least squares, switch times refined) gives ``xi``;
   the damping ratio does not change with rate (the model), so it is pooled
   over the groups and held while each group is fitted again for ``wn`` and
   the target steps (at 30 fps and fast rates the frames alone cannot separate
   ``xi`` from the step sizes, see :func:`lipcal.gestures.fit_gestures`, Notes).
   The opening steps are the gestures' ``s``, ``v = s / (T/4)``;
   :func:`lipcal.identify.compare_libraries` asks whether a cubic stiffness
   is needed;
5. :func:`lipcal.infer.infer` on the opening gestures' ``(s, v)`` per group and
   the identified ``xi`` (:mod:`lipcal.fit.observations`), with the systematic
   errors of :mod:`lipcal.fit.budget`;
6. a :class:`lipcal.profile.Profile`, validated, with diagnostics and provenance
   (:mod:`lipcal.fit.assemble`).

Stages 1-3 run per video, in worker processes (:mod:`lipcal.fit.workers`); the
entry points are in :mod:`lipcal.fit.pipeline`.

:func:`fit_trajectories` starts at stage 4 with trajectories (the synthesizer's
curves, tracks from elsewhere), :func:`fit_from_gestures` with gestures already
measured (their ``s`` and ``v`` as given), :func:`fit_observations` with per-rate
summaries; :func:`fit_videos` runs everything.

The same inputs and seed give the same profile (except ``provenance.created``).

Examples
--------
>>> from lipcal.profile import default_profile
>>> from lipcal.infer import observations_from_profile
>>> res = fit_observations(observations_from_profile(default_profile(), [190.0], n=20), seed=0)
>>> res.profile.strategy.label, res.profile.region("lower_lip").force_block["model"]
('undetermined', 'constant')
"""

from .budget import EDGE_SD_SYLLABLES, RATE_OFFSET_SD, SCALE_SD_MOUTH_WIDTH, SPEED_SD, TRACKING_GAIN_SD, XI_SPREAD_FLOOR
from .grouping import MIN_GESTURES, RATE_JUMP, RateGroup, group_gestures, group_utterances, utterance_groups
from .pipeline import FitResult, fit_from_gestures, fit_observations, fit_trajectories, fit_videos
from .workers import available_cores

__all__ = ["MIN_GESTURES", "RATE_JUMP", "TRACKING_GAIN_SD", "RATE_OFFSET_SD", "XI_SPREAD_FLOOR", "SPEED_SD",
           "SCALE_SD_MOUTH_WIDTH", "EDGE_SD_SYLLABLES", "RateGroup", "FitResult", "group_utterances",
           "utterance_groups", "group_gestures", "available_cores", "fit_observations", "fit_from_gestures",
           "fit_trajectories", "fit_videos"]
