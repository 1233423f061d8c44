#!/usr/bin/env bash
# Builds the Debian package from a configured and built tree and checks it:
# the files it holds, the Depends that dpkg-shlibdeps computed, the systemd
# unit (systemd-analyze verify, when present) and `fleetmap --version` of the
# binary extracted from it. cmake/Packaging.cmake says what goes in.
#
#   tools/package_deb.sh [BUILD_DIR [OUT_DIR]]   default build/ and BUILD_DIR/packages
#
# Prints the package's path last; exits non-zero with the reason on a failed check.
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=$(cd "${1:-$repo_root/build}" && pwd)
out_dir=${2:-$build_dir/packages}
fail() { echo "package_deb: FAILED: $*" >&2; exit 1; }

[[ -f "$build_dir/CPackConfig.cmake" ]] || fail "$build_dir is not a configured build (no CPackConfig.cmake)"
[[ -x "$build_dir/tools/fleetmap" ]] || fail "$build_dir/tools/fleetmap is not built"
version=$(sed -n 's/^set(CPACK_PACKAGE_VERSION "\(.*\)")$/\1/p' "$build_dir/CPackConfig.cmake")
[[ -n "$version" ]] || fail "no CPACK_PACKAGE_VERSION in $build_dir/CPackConfig.cmake"
arch=$(dpkg --print-architecture)
deb="$out_dir/fleetmap_${version}_${arch}.deb"

mkdir -p "$out_dir"
rm -f "$deb"
cpack --config "$build_dir/CPackConfig.cmake" -B "$out_dir" >"$out_dir/cpack.log" 2>&1 ||
  { cat "$out_dir/cpack.log" >&2; fail "cpack"; }
[[ -f "$deb" ]] || fail "cpack wrote no $deb"

contents=$(dpkg-deb --contents "$deb")
for file in ./usr/bin/fleetmap ./usr/lib/systemd/system/fleetmap-serve.service ./usr/lib/sysusers.d/fleetmap.conf; do
  grep -q " $file\$" <<<"$contents" || fail "$file is not in the package"
done
grep -q "/include/" <<<"$contents" && fail "the SDK's headers are in the runtime package"

[[ $(dpkg-deb --field "$deb" Package) == fleetmap ]] || fail "Package is not fleetmap"
[[ $(dpkg-deb --field "$deb" Version) == "$version" ]] || fail "Version is not $version"
depends=$(dpkg-deb --field "$deb" Depends)
for lib in libc6 libpq5 libsqlite3-0 libzstd1 libtbb12; do
  grep -q "\b$lib\b" <<<"$depends" || fail "Depends lacks $lib (dpkg-shlibdeps): $depends"
done

root="$out_dir/extracted"
rm -rf "$root"
dpkg-deb -x "$deb" "$root"
reported=$("$root/usr/bin/fleetmap" --version) || fail "the packaged fleetmap --version failed"
[[ $reported == "fleetmap $version (commit "* ]] || fail "fleetmap --version said: $reported"

unit="$root/usr/lib/systemd/system/fleetmap-serve.service"
grep -q '^ExecStart=/usr/bin/fleetmap serve ' "$unit" || fail "the unit does not run /usr/bin/fleetmap serve"
if command -v systemd-analyze >/dev/null; then
  # verify wants the ExecStart binary: point it at the extracted one. It
  # exits 0 on unknown keys and bad values, so any message is a failure.
  checked="$out_dir/fleetmap-serve.service"
  sed "s|/usr/bin/fleetmap|$root/usr/bin/fleetmap|" "$unit" >"$checked"
  messages=$(systemd-analyze verify --man=no "$checked" 2>&1) || fail "systemd-analyze verify: $messages"
  [[ -z "$messages" ]] || fail "systemd-analyze verify: $messages"
fi

echo "package_deb: ok: $(dpkg-deb --field "$deb" Package) $version, $(grep -c . <<<"$contents") entries, $reported"
echo "$deb"
