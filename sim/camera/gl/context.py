"""pyrender's headless context with our shader installed, a float32 framebuffer and read-back.

pyrender has no public custom-shader API (its issue #181). What it does have is a per-renderer
program cache (``OffscreenRenderer._renderer._program_cache``) that compiles programs from a
shader directory with text defines; we replace it with one that reads our shaders (with a small
``#include`` step), so pyrender compiles, caches and deletes our programs with its own context.
pyrender's 8-bit, 4x MSAA read-back is not used: we draw one full-screen triangle into our own
RGBA32F framebuffer and read floats. Uniforms are set with glUniform* directly (pyrender's
``set_uniform`` sends 3x3 matrices as 4x4 and swallows GL errors).

The trick touches private attributes, so pyrender is pinned exactly (pyproject) and
:func:`check_pyrender` refuses any other version; tests/test_gl_engine.py tests the trick.
"""

from __future__ import annotations

import ctypes
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

PYRENDER_VERSION = "0.1.45"
SHADER_DIR = Path(__file__).resolve().parent.parent / "shaders"
_INCLUDE = re.compile(r'^#include\s+"([^"]+)"\s*$', re.MULTILINE)

# Imported lazily (EGL must be chosen before PyOpenGL loads): see GlContext.open().
gl: Any = None


def _import_gl() -> Any:
    global gl
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if os.environ["PYOPENGL_PLATFORM"] != "egl":
        raise RuntimeError(
            f"the GL engine renders headless through EGL; PYOPENGL_PLATFORM is "
            f"{os.environ['PYOPENGL_PLATFORM']!r}"
        )
    from OpenGL import GL

    gl = GL
    return GL


def check_pyrender() -> Any:
    """Import pyrender and refuse a version the program-cache trick was not tested with."""
    _import_gl()
    import pyrender

    if pyrender.__version__ != PYRENDER_VERSION:
        raise RuntimeError(
            f"sim.camera.gl needs pyrender {PYRENDER_VERSION} exactly (it replaces the private "
            f"program cache); found {pyrender.__version__}"
        )
    return pyrender


def expand_includes(path: Path, seen: tuple[Path, ...] = ()) -> str:
    """Shader text with ``#include "file"`` lines replaced by the files (relative to ``path``)."""
    if path in seen:
        raise ValueError(f"shader include cycle at {path}")
    text = path.read_text()

    def sub(m: re.Match[str]) -> str:
        return expand_includes(path.parent / m.group(1), (*seen, path))

    return _INCLUDE.sub(sub, text)


_IFDEF = re.compile(r"#ifdef\s+([a-zA-Z_][a-zA-Z_0-9]*)\s*$", re.MULTILINE)
_IFNDEF = re.compile(r"#ifndef\s+([a-zA-Z_][a-zA-Z_0-9]*)\s*$", re.MULTILINE)


def preprocess(path: Path, defines: dict[str, Any]) -> str:
    """What pyrender 0.1.45's ShaderProgram._load does to a shader's text (``#ifdef NAME`` to
    ``#if 1/0``, then each define's name replaced by its value), after expanding includes."""
    text = expand_includes(path)
    text = _IFDEF.sub(lambda m: "#if 1" if m.group(1) in defines else "#if 0", text)
    text = _IFNDEF.sub(lambda m: "#if 0" if m.group(1) in defines else "#if 1", text)
    for name, value in defines.items():
        text = text.replace(name, str(value))
    return text


def make_program_cache(shader_dir: Path = SHADER_DIR) -> Any:
    """A pyrender ShaderProgramCache over ``shader_dir`` whose programs expand includes.

    It keeps pyrender's contract (``get_program(vs, fs, gs, defines)`` keyed by context, file
    names and defines; ``clear()`` deletes every program, which ``Renderer.delete()`` calls), so
    it can stand in the renderer's ``_program_cache`` slot.
    """
    from OpenGL import contextdata
    from pyrender import shader_program as sp

    class _Program(sp.ShaderProgram):
        def _load(self, shader_filename: str) -> str:
            return preprocess(Path(shader_filename), self.defines)

    class _Cache(sp.ShaderProgramCache):
        def get_program(
            self,
            vertex_shader: str,
            fragment_shader: str,
            geometry_shader: str | None = None,
            defines: dict[str, Any] | None = None,
        ) -> Any:
            defines = dict(defines or {})
            names = [Path(f).name for f in (vertex_shader, fragment_shader, geometry_shader) if f]
            key = (
                contextdata.getContext(),
                *sorted([(n, 1) for n in names] + [(d, v) for d, v in defines.items()]),
            )
            if key not in self._program_cache:
                full = [
                    os.path.join(self.shader_dir, f) if f else None
                    for f in (vertex_shader, fragment_shader, geometry_shader)
                ]
                self._program_cache[key] = _Program(full[0], full[1], full[2], defines=defines)
            return self._program_cache[key]

    return _Cache(shader_dir=str(shader_dir))


# Texture units of the shader's samplers.
_UNITS = {"u_params": 0, "u_pattern": 1, "u_sat": 2, "u_positions": 3, "u_probe": 4}


class GlContext:
    """One EGL context (through pyrender) with our program(s), textures and a float framebuffer.

    Construction does nothing; :meth:`open` creates the context, :meth:`close` frees it.
    """

    _live = 0  # open contexts in this process (they share one EGL display)

    def __init__(self) -> None:
        self._offscreen: Any = None
        self._cache: Any = None
        self._vao: Any = None
        self._quad_vao: Any = None  # the defect pass's rectangles (draw(overlay=...))
        self._quad_vbo: Any = None
        self._fbo: Any = None
        self._colour: Any = None
        self._fbo_size = (0, 0)
        self._textures: dict[str, Any] = {}
        # per context, what need not be repeated each draw: the key of what each texture holds
        # (upload(key=...)), uniform locations per program, programs whose samplers are set
        self._keys: dict[str, Any] = {}
        self._locations: dict[tuple[int, str], int] = {}

    @property
    def is_open(self) -> bool:
        return self._offscreen is not None

    @property
    def program_cache(self) -> Any:
        """The cache installed in pyrender's renderer (tests check the trick took)."""
        return self._offscreen._renderer._program_cache if self._offscreen else None

    def open(self) -> None:
        if self._offscreen is not None:
            return
        pyrender = check_pyrender()
        self._offscreen = pyrender.OffscreenRenderer(1, 1)
        GlContext._live += 1
        renderer = self._offscreen._renderer
        if not hasattr(renderer, "_program_cache"):
            raise RuntimeError("pyrender's renderer has no _program_cache: the shader trick broke")
        renderer._program_cache.clear()
        self._cache = make_program_cache(SHADER_DIR)
        renderer._program_cache = self._cache
        self._offscreen._platform.make_current()
        self._vao = gl.glGenVertexArrays(1)
        self._quad_vao = gl.glGenVertexArrays(1)
        self._quad_vbo = gl.glGenBuffers(1)
        for name in _UNITS:
            self._textures[name] = gl.glGenTextures(1)

    def _make_current(self) -> None:
        # several engines (contexts) may live in one process: each call makes its own current.
        # If ours died (pyrender's delete() elsewhere in the process eglTerminates the display
        # every context shares), drop its handles without GL calls and open a fresh one.
        try:
            self._offscreen._platform.make_current()
        except Exception:
            self._forget()
            self.open()
            self._offscreen._platform.make_current()

    def _forget(self) -> None:
        if self._offscreen is not None:
            GlContext._live -= 1
            self._offscreen._renderer = None
            self._offscreen._platform = None
        self._offscreen = None
        self._cache = None
        self._fbo = self._colour = self._vao = self._quad_vao = self._quad_vbo = None
        self._fbo_size = (0, 0)
        self._textures = {}
        self._keys = {}
        self._locations = {}

    def program(self, defines: dict[str, Any], vertex: str = "camera.vert") -> Any:
        """Our program for these compile-time constants, compiled once per context:
        camera.frag behind the full-screen triangle (``camera.vert``) or behind rectangles
        (``camera_quads.vert``, the defect pass)."""
        self._make_current()
        prog = self._cache.get_program(vertex, "camera.frag", defines=defines)
        if not prog._in_context():
            prog._add_to_context()
        return prog

    def upload(self, name: str, data: np.ndarray, key: Any = None) -> None:
        """A float32 RGBA texture: (H, W, 4) as a 2D texture, (L, H, W, 4) as a 2D array.
        With a ``key`` equal to the last upload's key for ``name`` (same data), nothing is
        done: the texture already holds it. ``key=None`` always uploads."""
        self._make_current()
        if key is not None and self._keys.get(name) == key:
            return
        self._keys.pop(name, None)
        data = np.ascontiguousarray(data, dtype=np.float32)
        gl.glActiveTexture(gl.GL_TEXTURE0 + _UNITS[name])
        target = gl.GL_TEXTURE_2D_ARRAY if data.ndim == 4 else gl.GL_TEXTURE_2D
        gl.glBindTexture(target, self._textures[name])
        # without NEAREST (and no mipmaps) the texture is incomplete and texelFetch reads zeros
        gl.glTexParameteri(target, gl.GL_TEXTURE_MIN_FILTER, gl.GL_NEAREST)
        gl.glTexParameteri(target, gl.GL_TEXTURE_MAG_FILTER, gl.GL_NEAREST)
        if data.ndim == 4:
            layers, h, w, _ = data.shape
            gl.glTexImage3D(
                target, 0, gl.GL_RGBA32F, w, h, layers, 0, gl.GL_RGBA, gl.GL_FLOAT, data
            )
        else:
            h, w, _ = data.shape
            gl.glTexImage2D(target, 0, gl.GL_RGBA32F, w, h, 0, gl.GL_RGBA, gl.GL_FLOAT, data)
        if key is not None:
            self._keys[name] = key

    def _location(self, pid: int, name: str) -> int:
        loc = self._locations.get((pid, name))
        if loc is None:
            loc = self._locations[(pid, name)] = int(gl.glGetUniformLocation(pid, name))
            if name in _UNITS and loc != -1:  # samplers: fixed units, set once per program
                gl.glUniform1i(loc, _UNITS[name])
        return loc

    def _ensure_fbo(self, width: int, height: int) -> None:
        if self._fbo_size == (width, height):
            gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._fbo)
            return
        if self._fbo is not None:
            gl.glDeleteFramebuffers(1, [self._fbo])
            gl.glDeleteTextures([self._colour])
        self._colour = gl.glGenTextures(1)
        gl.glActiveTexture(gl.GL_TEXTURE0 + len(_UNITS))
        gl.glBindTexture(gl.GL_TEXTURE_2D, self._colour)
        gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MIN_FILTER, gl.GL_NEAREST)
        gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MAG_FILTER, gl.GL_NEAREST)
        gl.glTexImage2D(
            gl.GL_TEXTURE_2D, 0, gl.GL_RGBA32F, width, height, 0, gl.GL_RGBA, gl.GL_FLOAT, None
        )
        self._fbo = gl.glGenFramebuffers(1)
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._fbo)
        gl.glFramebufferTexture2D(
            gl.GL_FRAMEBUFFER, gl.GL_COLOR_ATTACHMENT0, gl.GL_TEXTURE_2D, self._colour, 0
        )
        status = gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER)
        if status != gl.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"float framebuffer incomplete (status 0x{int(status):x})")
        self._fbo_size = (width, height)

    def _use(self, program: Any, ints: dict[str, Any]) -> None:
        pid = program._program_id
        gl.glUseProgram(pid)
        for name in _UNITS:
            self._location(pid, name)
        for name, value in ints.items():
            loc = self._location(pid, name)
            if loc == -1:
                continue
            if isinstance(value, tuple):
                gl.glUniform2i(loc, *value)
            else:
                gl.glUniform1i(loc, int(value))

    def draw(
        self,
        program: Any,
        width: int,
        height: int,
        ints: dict[str, Any],
        overlay: tuple[Any, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Shade a width x height framebuffer with ``program``; return it as float32 (H, W, 4),
        row 0 the framebuffer's bottom row (the shader's gl_FragCoord.y = 0).

        ``overlay``: a second program and its points ((N, 2) float32 framebuffer pixel
        coordinates, sprites of the size its vertex shader sets), drawn after the first over
        the same framebuffer and added to it by blending (ONE, ONE: float32 addition); the
        sprites must cover no pixel twice."""
        self._make_current()
        self._ensure_fbo(width, height)
        gl.glViewport(0, 0, width, height)
        gl.glDisable(gl.GL_DEPTH_TEST)
        gl.glDisable(gl.GL_BLEND)
        gl.glDisable(gl.GL_MULTISAMPLE)
        self._use(program, ints)
        gl.glBindVertexArray(self._vao)
        gl.glDrawArrays(gl.GL_TRIANGLES, 0, 3)
        if overlay is not None and len(overlay[1]):
            second, verts = overlay
            self._use(second, {**ints, "u_fb": (width, height)})
            verts = np.ascontiguousarray(verts, dtype=np.float32)
            gl.glBindVertexArray(self._quad_vao)
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, self._quad_vbo)
            gl.glBufferData(gl.GL_ARRAY_BUFFER, verts.nbytes, verts, gl.GL_STREAM_DRAW)
            gl.glEnableVertexAttribArray(0)
            gl.glVertexAttribPointer(0, 2, gl.GL_FLOAT, gl.GL_FALSE, 0, ctypes.c_void_p(0))
            gl.glEnable(gl.GL_BLEND)
            gl.glBlendEquation(gl.GL_FUNC_ADD)
            gl.glBlendFunc(gl.GL_ONE, gl.GL_ONE)
            gl.glEnable(gl.GL_PROGRAM_POINT_SIZE)
            gl.glDrawArrays(gl.GL_POINTS, 0, len(verts))
            gl.glDisable(gl.GL_BLEND)
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, 0)
        gl.glBindVertexArray(0)
        out = np.empty((height, width, 4), dtype=np.float32)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 4)
        gl.glReadPixels(0, 0, width, height, gl.GL_RGBA, gl.GL_FLOAT, out)
        err = gl.glGetError()
        if err != gl.GL_NO_ERROR:
            raise RuntimeError(f"GL error 0x{int(err):x} in the camera shader's draw")
        return out

    def close(self) -> None:
        if self._offscreen is None:
            return
        try:
            self._offscreen._platform.make_current()
        except Exception:  # the context is already gone (terminated elsewhere)
            self._forget()
            return
        if self._fbo is not None:
            gl.glDeleteFramebuffers(1, [self._fbo])
            gl.glDeleteTextures([self._colour])
        gl.glDeleteTextures(list(self._textures.values()))
        gl.glDeleteVertexArrays(2, [self._vao, self._quad_vao])
        gl.glDeleteBuffers(1, [self._quad_vbo])
        GlContext._live -= 1
        if GlContext._live == 0:
            self._offscreen.delete()  # pyrender clears its program cache (ours), terminates EGL
        else:
            # pyrender's delete() would eglTerminate the display every context of this process
            # shares, killing the other engines' contexts: free ours and destroy only it.
            from OpenGL import EGL

            platform = self._offscreen._platform
            self._offscreen._renderer.delete()
            EGL.eglMakeCurrent(
                platform._egl_display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT
            )
            EGL.eglDestroyContext(platform._egl_display, platform._egl_context)
            platform._egl_context = None
            platform._egl_display = None
            self._offscreen._renderer = None
            self._offscreen._platform = None
        self._offscreen = None
        self._cache = None
        self._fbo = self._colour = self._vao = self._quad_vao = self._quad_vbo = None
        self._fbo_size = (0, 0)
        self._textures = {}
        self._keys = {}
        self._locations = {}
