#!/bin/sh
# SPDX-License-Identifier: MPL-2.0
# Called by meson: builds the plugin with cargo and copies it where meson expects it.
# usage: cargo-build.sh SOURCE_DIR BUILD_DIR OUTPUT
# Cargo's target folder is BUILD_DIR/target, or CARGO_TARGET_DIR where that is set (as cargo
# itself would have it): scripts/test sets it to the checkout's, which has built the plugin
# already, rather than building it from scratch a second time.
set -eu
src="$1"; build="$2"; out="$3"
target="${CARGO_TARGET_DIR:-$build/target}"
# The libraries of the workspace's default members, as README's `cargo build --release`
# builds them: `-p gst-plugin-novelty` alone would build the core and its dependencies again,
# with other features (the test kit's image has PNG).
cargo build --release --manifest-path "$src/Cargo.toml" --target-dir "$target" --lib
cp "$target/release/libgstnovelty.so" "$out"
