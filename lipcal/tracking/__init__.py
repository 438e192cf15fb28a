"""Video in, lips found, points tracked: the front end of the pipeline.

=================  =====================================================
:mod:`.video`      frames, timestamps and audio from PyAV, streamed
:mod:`.face`       the face box and the six lip points in one frame
:mod:`.flow`       the improved optical flow (:class:`~.flow.LipFlow`)
:mod:`.flow_torch` the batched torch port of the flow's dense step
:mod:`.track`      points over a whole video: :class:`~.track.Tracks`
=================  =====================================================

Importing this package imports none of them (no OpenCV, PyAV or torch until a
module is used).
"""
