#!/usr/bin/env bash
# Builds a linkable librealsense2 2.56.5 from the PyPI wheel pyrealsense2==2.56.5.9235, whose Python extension
# module carries librealsense's whole C API (the rs2_* symbols). For machines without Intel's packages (librealsense2
# is not in Debian), e.g. CI. Usage: scripts/librealsense-from-wheel.sh [OUT_DIR]  (default: target/librealsense)
# Afterwards:  export PKG_CONFIG_PATH=OUT_DIR LD_LIBRARY_PATH=OUT_DIR  and build with --features realsense.
# Needs: python3 with pip, gcc, nm (binutils), patchelf, and the runtime libraries libusb-1.0-0 and libudev1.
set -euo pipefail
out="$(realpath -m "${1:-target/librealsense}")"
mkdir -p "$out"
cd "$out"
if [[ -f librealsense2.so.2.56 && -f realsense2.pc ]]; then
  echo "librealsense2 already in $out"
  exit 0
fi
wheel=pyrealsense2-2.56.5.9235-cp311-cp311-manylinux1_x86_64.whl
if [[ ! -f $wheel ]]; then
  python3 -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 --platform manylinux1_x86_64 \
    pyrealsense2==2.56.5.9235 -d .
fi
module=pyrealsense2/pyrealsense2.cpython-311-x86_64-linux-gnu.so
python3 - "$wheel" "$module" <<'PY'
import sys, zipfile
zipfile.ZipFile(sys.argv[1]).extract(sys.argv[2], ".")
PY
# The module leaves the CPython API undefined (~155 symbols). A stub library defines each as a function that aborts:
# the C API never calls them; only the Python bindings would.
nm -D --undefined-only "$module" | awk '{print $NF}' | grep -E '^_?Py' | sort -u > py-symbols.txt
{
  echo '#include <stdlib.h>'
  while read -r s; do echo "void $s(void) { abort(); }"; done < py-symbols.txt
} > pystub.c
gcc -shared -fPIC -O1 -o libnozzle_pystub.so pystub.c
cp "$module" librealsense2.so.2.56
# One patchelf operation per call: combined calls corrupt the file.
patchelf --set-soname librealsense2.so.2.56 librealsense2.so.2.56
patchelf --add-needed libnozzle_pystub.so librealsense2.so.2.56
patchelf --set-rpath '$ORIGIN' librealsense2.so.2.56
ln -sf librealsense2.so.2.56 librealsense2.so
cat > realsense2.pc <<PC
prefix=$out
libdir=$out
includedir=$out/include

Name: realsense2
Description: librealsense2 2.56.5 C API, from the pyrealsense2 wheel
Version: 2.56.5
Libs: -L$out -lrealsense2
Cflags:
PC
rm -rf pyrealsense2
echo "librealsense2 in $out ($(wc -l < py-symbols.txt) Python symbols stubbed)"
