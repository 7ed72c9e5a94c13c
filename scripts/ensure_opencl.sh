# Sourced by test.sh and demo.sh inside the activated .venv: PyPI's PoCL 3.0 (pyopencl[pocl]) fails
# every kernel build with "unknown target CPU 'generic'" on CPUs its LLVM does not know; Debian's
# pocl-opencl-icd picks a kernel library per CPU and works there. Says which device the kernels run
# on; where none builds, installs Debian's PoCL if it can (root with apt-get) and asks again.
describe="from ltcrender import runtime; print('OpenCL device:', runtime.get_runtime().description)"
if ! python -c "$describe" 2>/dev/null; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "no OpenCL device here builds kernels; installing Debian's pocl-opencl-icd"
        apt-get install -y -qq pocl-opencl-icd >/dev/null 2>&1 \
            || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq pocl-opencl-icd >/dev/null 2>&1; } \
            || echo "apt-get install pocl-opencl-icd failed"
    fi
    python -c "$describe"
fi
