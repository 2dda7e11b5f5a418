"""Procedural demo content: songs (:mod:`choreocam.synth.music`) and dances on their beats (:mod:`.dance`)."""
