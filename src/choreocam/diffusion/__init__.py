"""Generic diffusion maths: noise schedules, parameterizations, samplers, guidance and the sampling loop.

It knows nothing of dance, cameras or files (ARCHITECTURE.md 5.2): tensors in, tensors out.
"""
