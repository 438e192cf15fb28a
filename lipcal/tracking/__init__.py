"""Video in, lips found, points tracked: the front end of the pipeline.

=================  =====================================================
:mod:`.video`      frames, timestamps and audio from PyAV, streamed
:mod:`.points`     the six points, and their indices in other tools' landmark layouts
:mod:`.landmarks`  the lips from a learned face-landmark model (MediaPipe Face Mesh)
:mod:`.refine`     the landmark model's points moved onto the lip edges
:mod:`.face`       the face box and lip colour (the colour finder), exposure checks
:mod:`.flow`       the improved optical flow (:class:`~.flow.LipFlow`)
:mod:`.anchor`     the flow anchored by the landmarks: blend, confidence, lost
:mod:`.flow_torch` the batched torch port of the flow's dense step
:mod:`.track`      points over a whole video: :class:`~.track.Tracks`
=================  =====================================================

Importing this package imports none of them (no OpenCV, PyAV, MediaPipe or torch
until a module is used).
"""
