#!/bin/bash
# Builds the whole GPU payload (mujoco, mujoco-mjx, trimesh, glfw and warp-lang, unpacked as
# one site-packages tree) as one tar.xz split into four ~21 MB parts, .sp1/p1 ... .sp4/p4
# (run here, in the repo root; ~6 min). Each part travels in its own device call, one after the
# other on the warm machine; each call copies its part to /tmp/wp, and the last one unpacks
# them into /tmp/site (benchmarks/gpu_call_trace.sh does). Why four: on 2026-12-16 every call
# that carried 53-61 MB (.whl + .wp1, or .wp2: warp_payload.sh) found the machine given back
# when it came after another call, while 21 MB calls found it warm (NOTES section 14).
# Left out of the tree: MuJoCo's experimental viewer/studio, headers and MJX's test models,
# Warp's examples, tests and CPU compiler (warp-clang.so).
set -e
tmp=$(mktemp -d)
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 \
    --platform manylinux_2_17_x86_64 --platform any -d "$tmp/whl" \
    mujoco==3.17.0 mujoco-mjx==3.17.0 trimesh glfw warp-lang==1.18.0
mkdir "$tmp/site"
for w in "$tmp"/whl/*.whl; do unzip -q -o "$w" -d "$tmp/site"; done
(cd "$tmp/site" && rm -rf mujoco/experimental mujoco/include mujoco/mjx/test_data \
    mujoco/mjx/integration_test warp/examples warp/tests warp/bin/warp-clang.so \
    && tar cf - . | xz -9e -T2 > "$tmp/site.tar.xz")
split -n 4 -d -a 1 "$tmp/site.tar.xz" "$tmp/part."
for i in 1 2 3 4; do
    mkdir -p .sp$i
    mv "$tmp/part.$((i - 1))" .sp$i/p$i
    grep -qx "/.sp$i/" .git/info/exclude || echo "/.sp$i/" >> .git/info/exclude
done
ls -l .sp*/p*
rm -rf "$tmp"
