"""Preview rendering on a CPU: a headless OpenGL renderer (skinned MMD meshes, capsule skeletons), H.264 video
with the music, and storyboards.

Importing this package needs none of the rendering dependencies; moderngl, an OpenGL driver, Pillow and
ffmpeg are loaded when something is drawn or encoded, with an error that says what to install.
"""
