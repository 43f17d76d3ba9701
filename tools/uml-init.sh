#!/bin/sh
# PID 1 inside User-Mode Linux (started by tools/uml-run; see
# /work/shared/reference/real-socketcan-in-ci.md and docs/service.md).
#
# The host's root is mounted over hostfs. The kernel passes unknown
# `key=value` boot parameters to init as environment variables: uml-run sets
# canav_job=<host directory> holding `cmd.sh` (the command, its working
# directory and environment); this script writes `output` (stdout and stderr of
# the command) and `status` (its exit status) there, then halts the machine.

PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
export PATH
JOB="${canav_job:-}"

fail() {
    echo "uml-init: $*" >&2
    [ -n "$JOB" ] && [ -d "$JOB" ] && { echo "uml-init: $*" >>"$JOB/output"; echo 125 >"$JOB/status"; }
    sync
    poweroff -f
}

mount -t proc proc /proc 2>/dev/null
mount -t sysfs sysfs /sys 2>/dev/null
mount -t devtmpfs devtmpfs /dev 2>/dev/null
mkdir -p /dev/shm /dev/pts 2>/dev/null
mount -t tmpfs tmpfs /dev/shm 2>/dev/null
mount -t devpts devpts /dev/pts 2>/dev/null
mount -t tmpfs tmpfs /run 2>/dev/null

[ -n "$JOB" ] && [ -f "$JOB/cmd.sh" ] || fail "no job directory (canav_job=$JOB)"

MODDIR="/usr/lib/uml/modules/$(uname -r)/kernel"
for m in net/can/can.ko net/can/can-raw.ko net/can/can-bcm.ko \
         drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko; do
    insmod "$MODDIR/$m" 2>>"$JOB/output" || fail "insmod $m failed"
done
ip link set lo up 2>>"$JOB/output"
ip link add dev vcan0 type vcan 2>>"$JOB/output" || fail "ip link add vcan0 failed"
ip link set up vcan0 2>>"$JOB/output" || fail "ip link set up vcan0 failed"

sh "$JOB/cmd.sh" >>"$JOB/output" 2>&1 </dev/null
echo $? >"$JOB/status"
sync
poweroff -f
