#!/usr/bin/env bash
# Build the real HFO stack (HFO, its rcssserver and librcsc forks) headless, from local source
# trees, for playing this project's policies in the real server (docs/hfo.md).
#
#   bash experiments/hfo/build_hfo.sh HFO_SRC RCSSSERVER_SRC LIBRCSC_SRC [OUT_DIR] [VENV]
#
# HFO_SRC, RCSSSERVER_SRC, LIBRCSC_SRC: checkouts of github.com/LARG/HFO, mhauskn/rcssserver and
# mhauskn/librcsc (nothing of them is copied into this repository). OUT_DIR (default
# ~/.cache/dcdac-jax/hfo) receives a copy of HFO_SRC, built and installed in place: its bin/HFO
# launcher, bin/rcssserver, the agent2d teams and HFO's Python client. VENV (default OUT_DIR/venv)
# is the virtual environment HFO's Python client is installed into (bin/HFO runs under it).
# HFO's CMakeLists.txt downloads the two forks at configure time; here each ExternalProject
# points at its local SOURCE_DIR instead, so the build needs no network. The soccerwindow2
# monitor and the additional teams (two more downloads) are switched off.
# Needs the Debian packages: cmake g++ make libboost-system-dev libboost-filesystem-dev flex
# libfl-dev zlib1g-dev (apt-get update && apt-get install -y ...). About 10 minutes on 2 cores.
set -euo pipefail

if [ $# -lt 3 ]; then
    sed -n 2,16p "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
hfo_src=$(realpath "$1")
rcss_src=$(realpath "$2")
rcsc_src=$(realpath "$3")
out=$(realpath -m "${4:-$HOME/.cache/dcdac-jax/hfo}")
venv=$(realpath -m "${5:-$out/venv}")
for d in "$hfo_src/src" "$rcss_src/src" "$rcsc_src/rcsc"; do
    [ -d "$d" ] || { echo "error: $d not found: pass the HFO, rcssserver and librcsc source trees" >&2; exit 2; }
done
if [ ! -e /usr/include/FlexLexer.h ]; then
    echo "error: FlexLexer.h is missing (rcssserver needs it): apt-get install -y libfl-dev flex" >&2
    exit 2
fi
for lib in boost/system/error_code.hpp boost/filesystem.hpp zlib.h; do
    [ -e "/usr/include/$lib" ] || { echo "error: /usr/include/$lib is missing: apt-get install -y libboost-system-dev libboost-filesystem-dev zlib1g-dev" >&2; exit 2; }
done

mkdir -p "$out"
rsync -a --delete --exclude build --exclude venv "$hfo_src"/ "$out"/src/ 2>/dev/null || {
    rm -rf "$out/src"; cp -a "$hfo_src" "$out/src"; }
cd "$out/src"
# the two downloads become local source directories (one line each instead of GIT_REPOSITORY/GIT_TAG)
python3 - "$rcss_src" "$rcsc_src" <<'PY'
import re, sys
rcss, rcsc = sys.argv[1], sys.argv[2]
text = open("CMakeLists.txt").read()
for name, src in (("rcssserver", rcss), ("librcsc", rcsc)):
    block = re.compile(r'(ExternalProject_Add\(%s\n)\s*GIT_REPOSITORY "[^"]*"\n\s*GIT_TAG "[^"]*"\n' % name)
    text, n = block.subn(r'\1  SOURCE_DIR "%s"\n' % src, text)
    if n != 1 and ('SOURCE_DIR "%s"' % src) not in text:
        sys.exit(f"CMakeLists.txt: no ExternalProject_Add({name}) block with GIT_REPOSITORY/GIT_TAG to point at {src}")
open("CMakeLists.txt", "w").write(text)
PY
mkdir -p build && cd build
cmake -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBUILD_SOCCERWINDOW=False -DINSTALL_ADDITIONAL_TEAMS=False .. > cmake.log
make -j"$(nproc)" > make.log 2>&1 || { tail -30 make.log; exit 1; }
make install > install.log 2>&1
cd "$out/src"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q numpy
"$venv/bin/pip" install -q .
{
    echo "{"
    echo "  \"hfo\": \"$(git -C "$hfo_src" rev-parse HEAD 2>/dev/null || echo unknown)\","
    echo "  \"rcssserver\": \"$(git -C "$rcss_src" rev-parse HEAD 2>/dev/null || echo unknown)\","
    echo "  \"librcsc\": \"$(git -C "$rcsc_src" rev-parse HEAD 2>/dev/null || echo unknown)\","
    echo "  \"built\": \"$(date -u +%Y-%m-%dT%H:%M:%SZ)\""
    echo "}"
} > "$out/versions.json"
echo "built: $out/src/bin/HFO (run it with $venv/bin/python; versions in $out/versions.json)"
