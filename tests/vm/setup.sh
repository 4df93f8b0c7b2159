#!/usr/bin/env bash
# Prepares the VM harness that runs commands on a real vcan0 where the host kernel
# has no CAN: installs the Debian packages it needs, fetches a stock Debian kernel
# into tests/vm/cache/ and builds a busybox initramfs whose /init (tests/vm/init.sh)
# loads the CAN and 9p modules, mounts the host's files and runs the command.
#
# Idempotent: a second run with everything in place changes nothing and needs no
# network. Options:
#   --refresh   fetch the kernel again even if the cache has one
#   --check     install nothing, fetch nothing: exit 0 if ready, 1 (naming the gap) if not
# Environment:
#   SRX_VM_CACHE       cache dir (default: tests/vm/cache beside this script)
#   SRX_VM_KERNEL_PKG  kernel package to use (default: what linux-image-amd64 depends on)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cache="${SRX_VM_CACHE:-$here/cache}"
refresh=0
check_only=0
for arg in "$@"; do
  case "$arg" in
    --refresh) refresh=1 ;;
    --check) check_only=1 ;;
    -h | --help)
      awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
      exit 0
      ;;
    *)
      echo "setup.sh: unknown argument '$arg' (try --help)" >&2
      exit 2
      ;;
  esac
done

say() { echo "vm-setup: $*"; }
die() {
  echo "vm-setup: error: $*" >&2
  exit 1
}

# Modules the guest needs, in load order. A module named here that the kernel has
# built in is fine; one that it has neither built in nor as a file is fatal only if
# it is in the required list.
MODULES_9P=(virtio_ring virtio virtio_pci_legacy_dev virtio_pci_modern_dev virtio_pci netfs fscache 9pnet 9pnet_virtio 9p)
MODULES_CAN=(can can-raw can-dev vcan)
REQUIRED=(can can-raw can-dev vcan 9pnet 9pnet_virtio 9p virtio_pci)

# ---------------------------------------------------------------- 1. packages
# command (or file) -> Debian package that provides it
declare -A need=(
  [qemu-system-x86_64]=qemu-system-x86
  [cpio]=cpio
  [candump]=can-utils
  [cansend]=can-utils
  [jq]=jq
  [xz]=xz-utils
  [zstd]=zstd
  [gzip]=gzip
)
missing=()
for cmd in "${!need[@]}"; do
  if ! command -v "$cmd" >/dev/null 2>&1; then missing+=("${need[$cmd]}"); fi
done
# ip is in sbin, which a non-root PATH may lack
[ -x /sbin/ip ] || [ -x /usr/sbin/ip ] || [ -x /bin/ip ] || missing+=(iproute2)
# The initramfs needs a statically linked busybox (the dynamic one would need the
# host's libraries before anything is mounted).
static_busybox() {
  [ -x /bin/busybox ] && ! ldd /bin/busybox >/dev/null 2>&1
}
if ! static_busybox; then missing+=(busybox-static); fi
# qemu's x86 BIOS comes with qemu-system-x86 as a dependency (seabios)
mapfile -t missing < <(printf '%s\n' "${missing[@]}" | sort -u | sed '/^$/d')

apt_updated=0
apt_update_once() {
  if [ "$apt_updated" = 0 ]; then
    say "apt-get update"
    apt-get update -qq || die "apt-get update failed: the VM harness needs Debian's package lists"
    apt_updated=1
  fi
}

if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$check_only" = 1 ]; then die "missing packages: ${missing[*]} (run: bash tests/vm/setup.sh)"; fi
  if [ "$(id -u)" != 0 ]; then
    die "missing packages: ${missing[*]}; run this script as root, or: sudo apt-get install ${missing[*]}"
  fi
  apt_update_once
  say "installing ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    -o DPkg::Lock::Timeout=600 "${missing[@]}" >/dev/null ||
    die "apt-get install ${missing[*]} failed"
  for cmd in "${!need[@]}"; do
    command -v "$cmd" >/dev/null 2>&1 || die "'$cmd' still missing after installing ${need[$cmd]}"
  done
  static_busybox || die "/bin/busybox is not a static binary after installing busybox-static"
else
  say "packages present (qemu-system-x86, busybox-static, cpio, can-utils, jq, xz-utils, zstd, iproute2)"
fi

# ---------------------------------------------------------------- 2. kernel
kdir="$cache/kernel"
kernel_ok() {
  [ -s "$kdir/vmlinuz" ] && [ -s "$kdir/config" ] && [ -s "$kdir/modules.9p" ] && [ -s "$kdir/modules.can" ] &&
    [ -s "$kdir/VERSION" ]
}
if kernel_ok && [ "$refresh" = 0 ]; then
  say "kernel cached: $(cat "$kdir/VERSION")"
else
  [ "$check_only" = 1 ] && die "no kernel in $kdir (run: bash tests/vm/setup.sh)"
  pkg="${SRX_VM_KERNEL_PKG:-}"
  if [ -z "$pkg" ]; then
    resolve() { apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/ {print $2; exit}'; }
    pkg="$(resolve || true)"
    if [ -z "$pkg" ]; then
      apt_update_once
      pkg="$(resolve || true)"
    fi
    [ -n "$pkg" ] || die "cannot tell which kernel package linux-image-amd64 depends on (apt-cache depends linux-image-amd64 gave nothing)"
  fi
  work="$(mktemp -d "${TMPDIR:-/tmp}/srx-vm-kernel.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
  say "downloading $pkg (about 70 MB)"
  # apt-get download writes into the current dir; _apt cannot write a root-owned
  # mktemp dir, so let it download unsandboxed there (the warning is harmless).
  (cd "$work" && apt-get download -qq "$pkg" 2>&1 | grep -v 'unsandboxed' >&2 || true)
  deb="$(ls "$work"/*.deb 2>/dev/null | head -n1 || true)"
  if [ -z "$deb" ]; then
    apt_update_once
    (cd "$work" && apt-get download -qq "$pkg" 2>&1 | grep -v 'unsandboxed' >&2 || true)
    deb="$(ls "$work"/*.deb 2>/dev/null | head -n1 || true)"
  fi
  [ -n "$deb" ] || die "apt-get download $pkg produced no .deb"
  say "unpacking $(basename "$deb")"
  dpkg-deb -x "$deb" "$work/x" || die "dpkg-deb -x $(basename "$deb") failed"
  vmlinuz="$(ls "$work"/x/boot/vmlinuz-* 2>/dev/null | head -n1 || true)"
  [ -n "$vmlinuz" ] || die "$pkg has no /boot/vmlinuz-*"
  kver="${vmlinuz##*/vmlinuz-}"
  mroot="$work/x/lib/modules/$kver"
  [ -d "$mroot/kernel" ] || die "$pkg has no /lib/modules/$kver/kernel"

  norm() { echo "$1" | tr - _; }
  # index: normalised module name -> file
  declare -A file_of=()
  while IFS= read -r f; do
    b="${f##*/}"
    b="${b%.xz}"
    b="${b%.zst}"
    b="${b%.gz}"
    b="${b%.ko}"
    file_of[$(norm "$b")]="$f"
  done < <(find "$mroot/kernel" -name '*.ko' -o -name '*.ko.xz' -o -name '*.ko.zst' -o -name '*.ko.gz')
  builtin_has() {
    [ -f "$mroot/modules.builtin" ] && grep -Eq "/$1\.ko$|/$(echo "$1" | tr _ -)\.ko$" "$mroot/modules.builtin"
  }
  staged="$work/modules"
  mkdir -p "$staged"
  declare -A done_mod=()
  # Writes the module (after its dependencies, from its .modinfo "depends=") as an
  # uncompressed .ko into $staged and its file name onto the given list.
  add_module() { # name list
    local n list f ko deps d
    n="$(norm "$1")"
    list="$2"
    [ -n "${done_mod[$n]:-}" ] && return 0
    f="${file_of[$n]:-}"
    if [ -z "$f" ]; then
      if builtin_has "$n"; then
        say "  $1: built into the kernel"
        done_mod[$n]=builtin
        return 0
      fi
      for r in "${REQUIRED[@]}"; do
        [ "$(norm "$r")" = "$n" ] && die "kernel $kver has no module '$1' (neither a file nor built in)"
      done
      say "  $1: not in this kernel (optional, skipped)"
      done_mod[$n]=absent
      return 0
    fi
    ko="$staged/$n.ko"
    case "$f" in
      *.ko.xz) xz -dc "$f" >"$ko" ;;
      *.ko.zst) zstd -qdc "$f" >"$ko" ;;
      *.ko.gz) gzip -dc "$f" >"$ko" ;;
      *) cp "$f" "$ko" ;;
    esac
    deps="$(tr '\0' '\n' <"$ko" | grep -a '^depends=' | head -n1 | cut -d= -f2 | tr , ' ')"
    done_mod[$n]="file"
    for d in $deps; do add_module "$d" "$list"; done
    echo "$n.ko" >>"$list"
  }
  : >"$work/modules.9p"
  : >"$work/modules.can"
  say "collecting modules for 9p: ${MODULES_9P[*]}"
  for m in "${MODULES_9P[@]}"; do add_module "$m" "$work/modules.9p"; done
  say "collecting modules for CAN: ${MODULES_CAN[*]}"
  for m in "${MODULES_CAN[@]}"; do add_module "$m" "$work/modules.can"; done

  rm -rf "$kdir.new"
  mkdir -p "$kdir.new"
  cp "$vmlinuz" "$kdir.new/vmlinuz"
  cp "$work/x/boot/config-$kver" "$kdir.new/config" 2>/dev/null || die "$pkg has no /boot/config-$kver"
  cp -r "$staged" "$kdir.new/modules"
  cp "$work/modules.9p" "$work/modules.can" "$kdir.new/"
  echo "$pkg $(dpkg-deb -f "$deb" Version) ($kver)" >"$kdir.new/VERSION"
  rm -rf "$kdir"
  mv "$kdir.new" "$kdir"
  rm -rf "$work"
  trap - EXIT
  say "kernel ready: $(cat "$kdir/VERSION"); modules: $(tr '\n' ' ' <"$kdir/modules.9p")$(tr '\n' ' ' <"$kdir/modules.can")"
fi

# An uncompressed vmlinux boots through its PVH entry (qemu -kernel with an ELF):
# no decompression under software emulation, which halves the boot's wall time.
# Where the kernel has no PVH entry, or extraction fails, the VM boots vmlinuz.
if [ ! -s "$kdir/vmlinux" ] && [ ! -e "$kdir/vmlinux.unusable" ]; then
  [ "$check_only" = 1 ] && die "vmlinux not extracted yet (run: bash tests/vm/setup.sh)"
  if grep -q '^CONFIG_PVH=y' "$kdir/config"; then
    extracted=0
    # the payload's compression: xz, zstd or gzip (magic bytes)
    for magic in $'\xfd7zXZ' $'\x28\xb5\x2f\xfd' $'\x1f\x8b\x08'; do
      for off in $(LC_ALL=C grep -abo "$magic" "$kdir/vmlinuz" 2>/dev/null | head -n 3 | cut -d: -f1); do
        case "$magic" in
          $'\xfd7zXZ') un=(xz -dc --single-stream) ;;
          $'\x28\xb5\x2f\xfd') un=(zstd -qdc) ;;
          *) un=(gzip -dc) ;;
        esac
        tail -c +"$((off + 1))" "$kdir/vmlinuz" | "${un[@]}" >"$kdir/vmlinux.tmp" 2>/dev/null || true
        if [ "$(head -c 4 "$kdir/vmlinux.tmp" 2>/dev/null | od -An -tx1 | tr -d ' ')" = 7f454c46 ]; then
          mv "$kdir/vmlinux.tmp" "$kdir/vmlinux"
          extracted=1
          break 2
        fi
      done
    done
    rm -f "$kdir/vmlinux.tmp"
    if [ "$extracted" = 1 ]; then
      say "extracted vmlinux (PVH boot, no decompression in the guest)"
    else
      say "cannot extract vmlinux from vmlinuz: the VM boots vmlinuz (slower)"
      : >"$kdir/vmlinux.unusable"
    fi
  else
    say "the kernel has no PVH entry: the VM boots vmlinuz"
    : >"$kdir/vmlinux.unusable"
  fi
fi

# ---------------------------------------------------------------- 3. initramfs
initrd="$cache/initramfs.cpio"
stamp_now="$(cat "$here/init.sh" "$kdir/VERSION" "$kdir/modules.9p" "$kdir/modules.can" /bin/busybox | sha256sum | cut -c1-16)"
if [ -s "$initrd" ] && [ "$(cat "$cache/initramfs.stamp" 2>/dev/null || true)" = "$stamp_now" ]; then
  say "initramfs up to date: $initrd"
else
  [ "$check_only" = 1 ] && die "initramfs missing or stale (run: bash tests/vm/setup.sh)"
  root="$(mktemp -d "${TMPDIR:-/tmp}/srx-vm-initramfs.XXXXXX")"
  trap 'rm -rf "$root"' EXIT
  mkdir -p "$root"/{bin,dev,proc,sys,tmp,mnt/root,mnt/hosttmp,results,etc/srx-vm,lib/modules}
  cp /bin/busybox "$root/bin/busybox"
  cp "$here/init.sh" "$root/init"
  chmod 755 "$root/init" "$root/bin/busybox"
  cp "$kdir"/modules/*.ko "$root/lib/modules/"
  cp "$kdir/modules.9p" "$kdir/modules.can" "$root/etc/srx-vm/"
  (cd "$root" && find . -print0 | cpio --null -o -H newc --quiet) >"$initrd.new"
  mv "$initrd.new" "$initrd"
  echo "$stamp_now" >"$cache/initramfs.stamp"
  rm -rf "$root"
  trap - EXIT
  say "initramfs built: $initrd ($(du -k "$initrd" | cut -f1) KiB)"
fi
say "ready (run: bash tests/vm/run-in-vm.sh -- CMD ...)"
