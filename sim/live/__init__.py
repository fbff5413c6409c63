"""The live app, ``t2f-live``: a person on camera puppeteers the dog.

cli       the command: set-up, sources, outputs, Ctrl-C
pipeline  capture -> transfer -> sinks, one thread a stage, on the source's own clock
contract  what a sink is given, as values: LiveMeta, DogChunk, PreviewFrame, LiveResult
sinks     the outputs: BVH, preview video, servo rig, MuJoCo viewer, stats JSON
bench     does the pipeline keep up with a camera here?  (``python -m sim.live.bench``)

The wing sits on top of the kit: it imports capture, t2f, sim and drivers; nothing imports it.
"""
