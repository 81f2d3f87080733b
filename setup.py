"""Build of the native MuJoCo callbacks (a plain shared library loaded with ctypes).

The library is compiled against the headers of the installed ``mujoco`` wheel and
linked to its ``libmujoco``; pyproject.toml pins ``mujoco`` to that minor version
because the callbacks read ``mjModel``/``mjData`` structs directly.
"""
import glob
import os

import mujoco
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

MUJOCO_DIR = os.path.dirname(mujoco.__file__)
LIBMUJOCO = os.path.basename(glob.glob(os.path.join(MUJOCO_DIR, "libmujoco.so*"))[0])


class BuildSharedLibrary(build_ext):
    """Builds a ctypes library: no Python module init symbol is needed."""

    def get_export_symbols(self, ext):
        return []


native = Extension(
    "gait_envs._gait_native",
    sources=sorted(glob.glob("gait_envs/native/*.c")),
    include_dirs=[os.path.join(MUJOCO_DIR, "include"), "gait_envs/native"],
    library_dirs=[MUJOCO_DIR],
    extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wno-unused-parameter"],
    extra_link_args=[f"-l:{LIBMUJOCO}", "-Wl,-rpath,$ORIGIN/../mujoco"],
    depends=glob.glob("gait_envs/native/*.h"),
)

setup(ext_modules=[native], cmdclass={"build_ext": BuildSharedLibrary})
