#!/bin/bash
# Builds the warp-lang payload for the GPU machine in two carry-sized parts (run here, in the
# repo root). warp-lang 1.18.0's wheel is 149 MB, over one device call's 64 MiB; without
# warp-clang.so (CPU kernels only) and its examples/tests it packs into a ~79 MB tar.xz, split
# into .wp1/part1 (24 MiB, carried with .whl in call A) and .wp2/part2 (carried in call B, the
# next call on the still-warm machine). Both folders must be in .git/info/exclude.
set -e
tmp=$(mktemp -d)
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 -d "$tmp" warp-lang==1.18.0
(cd "$tmp" && unzip -q warp_lang-*.whl && rm -rf warp/examples warp/tests warp/bin/warp-clang.so \
    && tar cf - warp warp_lang-1.18.0.dist-info | xz -9e -T2 > payload.tar.xz)
mkdir -p .wp1 .wp2
head -c $((24 * 1024 * 1024)) "$tmp/payload.tar.xz" > .wp1/part1
tail -c +$((24 * 1024 * 1024 + 1)) "$tmp/payload.tar.xz" > .wp2/part2
grep -qx "/.wp1/" .git/info/exclude || printf '/.wp1/\n/.wp2/\n' >> .git/info/exclude
ls -l .wp1/part1 .wp2/part2
rm -rf "$tmp"
