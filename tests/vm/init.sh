#!/bin/busybox sh
# /init of the VM harness's initramfs (busybox ash; built in by setup.sh).
#
# Loads the 9p and CAN modules, mounts the host's root read-only at /mnt/root and
# the writable exports (the results dir and any --out dirs) at their host paths
# inside it, creates vcan0, chroots and runs the job that run-in-vm.sh wrote into
# the results dir. Reports through the results export:
#   stdout, stderr   the job's output
#   status           the job's exit status (written last, atomically)
#   harness_error    one line, if the harness itself failed inside the guest
#   timing           guest uptime at job start and end
# then reboots, which (with qemu -no-reboot) ends qemu. A kernel panic reboots too
# (panic=-1), so the host never waits for a dead guest beyond its timeout.

/bin/busybox mkdir -p /proc /sys /dev /tmp /bin /sbin /usr/bin /usr/sbin
/bin/busybox --install -s
mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1
mount -t proc proc /proc
mount -t sysfs sysfs /sys
export PATH=/bin:/sbin:/usr/bin:/usr/sbin

R=/results
H=/mnt/root
log() { echo "srx-vm: $*"; }
finish() {
  sync
  # -f: no init to ask; the reset ends qemu (-no-reboot)
  reboot -f
  sleep 5
  poweroff -f
}
die() {
  log "FATAL: $*"
  if [ "$results_mounted" = 1 ]; then echo "$*" >"$R/harness_error"; fi
  finish
}
results_mounted=0
p9opts="trans=virtio,version=9p2000.L,msize=512000"

log "loading 9p modules"
for ko in $(cat /etc/srx-vm/modules.9p); do
  insmod "/lib/modules/$ko" || die "insmod $ko failed"
done

mount -t 9p -o "$p9opts,cache=none" results "$R" || die "cannot mount the results export (9p tag 'results')"
results_mounted=1
[ -f "$R/vm.conf" ] || die "no vm.conf in the results export"
# vm.conf sets RESULTS_PATH, OUT_PATHS, TMP_SHARES (space-separated absolute paths
# without spaces: run-in-vm.sh checks them)
. "$R/vm.conf"

# The host's root: read-only; cache=loose lets the guest keep file pages (the
# host's files don't change under a test run's feet).
mount -t 9p -o "$p9opts,cache=loose,ro" hostroot "$H" || die "cannot mount the host root (9p tag 'hostroot')"
[ -x "$H/bin/sh" ] || die "the host root has no /bin/sh"

# Keep the host's /tmp reachable before a tmpfs covers it: paths under /tmp that the
# job needs (its working dir, --share dirs) are bound back into the tmpfs.
if [ -d "$H/tmp" ]; then mount --bind "$H/tmp" /mnt/hosttmp || die "cannot bind the host's /tmp"; fi
mount -t proc proc "$H/proc" || die "cannot mount /proc in the chroot"
mount -t sysfs sysfs "$H/sys" || die "cannot mount /sys in the chroot"
mount -t devtmpfs devtmpfs "$H/dev" || die "cannot mount /dev in the chroot"
mkdir -p "$H/dev/pts" "$H/dev/shm"
mount -t devpts -o gid=5,mode=620,ptmxmode=666 devpts "$H/dev/pts" || die "cannot mount /dev/pts"
mount -t tmpfs -o mode=1777 tmpfs "$H/dev/shm" || die "cannot mount /dev/shm"
mount -t tmpfs -o mode=1777 tmpfs "$H/tmp" || die "cannot mount a tmpfs on /tmp"
for d in run var/tmp; do
  if [ -d "$H/$d" ]; then mount -t tmpfs -o mode=0755 tmpfs "$H/$d" || die "cannot mount a tmpfs on /$d"; fi
done
[ -d "$H/var/tmp" ] && chmod 1777 "$H/var/tmp"
for p in $TMP_SHARES; do
  mkdir -p "$H$p" && mount --bind "/mnt/hosttmp${p#/tmp}" "$H$p" || die "cannot keep $p visible under the guest's /tmp"
done

mkdir -p "$H$RESULTS_PATH" 2>/dev/null
mount --bind "$R" "$H$RESULTS_PATH" || die "cannot mount the results dir at $RESULTS_PATH"
i=0
for p in $OUT_PATHS; do
  mkdir -p "$H$p" 2>/dev/null
  mount -t 9p -o "$p9opts,cache=none" "out$i" "$H$p" || die "cannot mount --out $p (9p tag out$i)"
  i=$((i + 1))
done

log "loading CAN modules"
for ko in $(cat /etc/srx-vm/modules.can); do
  insmod "/lib/modules/$ko" || die "insmod $ko failed"
done
ip link set lo up || die "cannot bring up lo"
# busybox ip may not know the vcan kind: fall back to the host's iproute2 in the chroot
made_by="busybox ip"
if ! ip link add dev vcan0 type vcan 2>/dev/null; then
  made_by="the host's iproute2"
  hip=""
  for c in /sbin/ip /usr/sbin/ip /bin/ip /usr/bin/ip; do
    if [ -x "$H$c" ]; then
      hip="$c"
      break
    fi
  done
  [ -n "$hip" ] || die "busybox ip cannot create vcan0 and the host has no iproute2 ip"
  chroot "$H" "$hip" link add dev vcan0 type vcan || die "ip link add dev vcan0 type vcan failed"
fi
ip link set up vcan0 || die "ip link set up vcan0 failed"
[ -d /sys/class/net/vcan0 ] || die "vcan0 does not exist after creating it"
log "vcan0 up (created with $made_by)"

read -r t0 _ </proc/uptime
log "running the job (boot took ${t0}s)"
chroot "$H" /usr/bin/env -i /bin/bash --noprofile --norc "$RESULTS_PATH/job.sh" \
  </dev/null >>"$R/stdout" 2>>"$R/stderr"
rc=$?
read -r t1 _ </proc/uptime
echo "boot_s=$t0 end_s=$t1" >"$R/timing"
echo "$rc" >"$R/status.tmp" && mv "$R/status.tmp" "$R/status"
log "job exited with status $rc"
finish
