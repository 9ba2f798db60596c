project('gst-plugin-novelty',
  version: '0.1.0',
  license: 'MPL-2.0',
  meson_version: '>= 1.0.1')

# The plugin is built by cargo; meson drives it, installs it and runs the tests.
cargo = find_program('cargo')
dependency('gstreamer-1.0', version: '>= 1.22')
dependency('gstreamer-video-1.0', version: '>= 1.22')

plugins_install_dir = get_option('libdir') / 'gstreamer-1.0'

custom_target('gstnovelty',
  output: 'libgstnovelty.so',
  command: [find_program('scripts/cargo-build.sh'),
            meson.current_source_dir(), meson.current_build_dir(), '@OUTPUT@'],
  console: true,
  build_by_default: true,
  build_always_stale: true,
  install: true,
  install_dir: plugins_install_dir)

test('cargo test', cargo,
  args: ['test', '--manifest-path', meson.current_source_dir() / 'Cargo.toml',
         '--target-dir', meson.current_build_dir() / 'target'],
  env: ['G_DEBUG=fatal_warnings'],
  timeout: 3600,
  is_parallel: false)
