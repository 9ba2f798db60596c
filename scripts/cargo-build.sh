#!/bin/sh
# SPDX-License-Identifier: MPL-2.0
# Called by meson: builds the plugin with cargo and copies it where meson expects it.
# usage: cargo-build.sh SOURCE_DIR BUILD_DIR OUTPUT
set -eu
src="$1"; build="$2"; out="$3"
cargo build --release --manifest-path "$src/Cargo.toml" --target-dir "$build/target" \
    -p gst-plugin-novelty --lib
cp "$build/target/release/libgstnovelty.so" "$out"
