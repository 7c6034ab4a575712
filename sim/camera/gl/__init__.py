"""Internals of the GL camera engine (:mod:`sim.camera.gl_engine`): the pyrender context with
its program-cache trick and float framebuffer (:mod:`.context`), and the packing of scenes into
the shader's per-tile parameters (:mod:`.params`)."""
