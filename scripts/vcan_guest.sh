#!/usr/bin/env bash
# Run a command where SocketCAN vcan0 and vcan1 exist.
#
#   scripts/vcan_guest.sh [--timeout SECONDS] [--guest] [--stress N] -- COMMAND...
#   scripts/vcan_guest.sh --check-host
#
# * If this host already has a usable vcan0 (or can get one: `modprobe vcan`, `ip link add dev vcan0
#   type vcan`, `ip link set dev vcan0 mtu 72` for CAN FD, `ip link set up vcan0`, same for vcan1 as
#   far as possible), COMMAND runs directly on the host.
# * Otherwise (kernel without SocketCAN, e.g. CONFIG_CAN unset) it boots a throw-away QEMU guest:
#   Debian's own kernel (the package linux-image-amd64 currently depends on, unpacked, never installed)
#   and a small busybox initramfs that loads virtio + CAN modules, mounts the host's root over 9p,
#   chroots into it, creates and ups vcan0 and vcan1 (mtu 72: CAN FD), and runs COMMAND there. The guest
#   sees the host's files at the same paths (writes go to the host); /tmp, /run and /dev/shm are fresh tmpfs in the
#   guest, and there is no network apart from loopback.
#
# Either way COMMAND runs with cwd = project root, stdin from /dev/null, and <project>/.venv/bin first
# on PATH (pyenv shims removed from PATH). Its stdout and stderr are streamed to this script's stdout
# (merged, in the guest). The exit code is COMMAND's; 124 = timeout, 125 = this script failed.
#
# Options:
#   --timeout SECONDS   kill the run (QEMU, or COMMAND when run directly) after SECONDS (default 600)
#   --guest             use the guest even if this host has vcan
#   --stress N          N busy loops (normal priority) beside COMMAND where it runs (in the guest:
#                       they share its one vCPU), ended with it: COMMAND under CPU load
#   --check-host        exit 0 if COMMAND would run directly on this host (vcan0 usable), else 1
# Environment:
#   VCAN_GUEST_ACCEL=kvm|tcg   skip the accelerator detection
#   VCAN_GUEST_MEM=MiB         guest memory (default 2048)
#   VCAN_GUEST_CACHE=DIR       cache (default <project>/.cache/vcan-guest)
#   VCAN_GUEST_DEBUG=1         keep the job directory (serial console log, generated run script)
#   VCAN_GUEST_APPEND=...      extra guest kernel command line (debugging)
# The accelerator verdict is cached in the cache dir (accel.*): delete it to probe again.
#
# Host needs (installed with apt-get when missing and running as root): qemu-system-x86, kmod, xz-utils.
# Downloaded into the cache with `apt-get download`: the Debian kernel image and busybox-static.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
CACHE=${VCAN_GUEST_CACHE:-$ROOT/.cache/vcan-guest}
TIMEOUT=600
FORCE_GUEST=0
CHECK_HOST=0
STRESS=0
E_TIMEOUT=124
E_SELF=125

log() { printf 'vcan-guest: %s\n' "$*" >&2; }
die() { log "error: $*"; exit "$E_SELF"; }

usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "${BASH_SOURCE[0]}"; }

while (($#)); do
    case $1 in
        --timeout) [[ ${2:-} =~ ^[0-9]+$ ]] || die "--timeout needs a number of seconds"; TIMEOUT=$2; shift 2 ;;
        --timeout=*) TIMEOUT=${1#*=}; [[ $TIMEOUT =~ ^[0-9]+$ ]] || die "--timeout needs a number of seconds"; shift ;;
        --guest) FORCE_GUEST=1; shift ;;
        --stress) [[ ${2:-} =~ ^[0-9]+$ ]] || die "--stress needs a number of busy loops"; STRESS=$2; shift 2 ;;
        --check-host) CHECK_HOST=1; shift ;;
        -h|--help) usage; exit 0 ;;
        --) shift; break ;;
        *) usage >&2; die "unexpected argument '$1' (COMMAND goes after --)" ;;
    esac
done
(($# || CHECK_HOST)) || { usage >&2; die "no COMMAND given"; }

# ---------------------------------------------------------------------------------------------------
# Environment for COMMAND: the project's venv first on PATH, no pyenv shims.
venv_path() {
    local p out=() IFS=:
    for p in $PATH; do
        [[ -z $p || $p == */.pyenv/shims || $p == */.pyenv/plugins/*/shims ]] && continue
        out+=("$p")
    done
    [[ -x $ROOT/.venv/bin/python ]] && out=("$ROOT/.venv/bin" "${out[@]}")
    printf '%s' "${out[*]}"
}
export PATH="$(venv_path)"
[[ -x $ROOT/.venv/bin/python ]] && export VIRTUAL_ENV="$ROOT/.venv"
[[ -x $ROOT/.venv/bin/python ]] || log "warning: $ROOT/.venv/bin/python not found; PATH left as is"

# Run "$@" in the background and wait for it, killing it (by PID) after $TIMEOUT seconds.
CHILD=
on_signal() {
    if [[ -n $CHILD ]]; then
        kill -TERM "$CHILD" 2>/dev/null
        wait "$CHILD" 2>/dev/null
    fi
    stop_stress
    exit 130
}
run_bounded() {
    local deadline=$((SECONDS + TIMEOUT)) rc
    "$@" </dev/null &
    CHILD=$!
    while kill -0 "$CHILD" 2>/dev/null; do
        if ((SECONDS >= deadline)); then
            log "timeout after ${TIMEOUT}s: killing PID $CHILD ($1)"
            kill -TERM "$CHILD" 2>/dev/null || true
            local grace=$((SECONDS + 10))
            while kill -0 "$CHILD" 2>/dev/null && ((SECONDS < grace)); do sleep 0.2; done
            kill -KILL "$CHILD" 2>/dev/null || true
            wait "$CHILD" 2>/dev/null || true
            CHILD=
            return "$E_TIMEOUT"
        fi
        sleep 0.2
    done
    rc=0; wait "$CHILD" || rc=$?
    CHILD=
    return "$rc"
}
trap on_signal INT TERM HUP

# --stress N on this host (direct mode): busy loops, ended by their PIDs.
STRESS_PIDS=()
start_stress() {
    local i
    for ((i = 0; i < STRESS; i++)); do ( while :; do :; done ) & STRESS_PIDS+=($!); done
    ((STRESS == 0)) || log "stress: $STRESS busy loops beside the command (PIDs ${STRESS_PIDS[*]})"
}
stop_stress() {
    ((${#STRESS_PIDS[@]} == 0)) || kill "${STRESS_PIDS[@]}" 2>/dev/null || true
    STRESS_PIDS=()
}

# ---------------------------------------------------------------------------------------------------
# Direct mode: a host with SocketCAN.
iface_up() { [[ -e /sys/class/net/$1/flags ]] && (( $(cat "/sys/class/net/$1/flags") & 1 )); }
ensure_host_vcan() {  # $1 = interface; succeeds if it exists and is up afterwards
    local i=$1
    if [[ ! -e /sys/class/net/$i ]]; then
        modprobe vcan >/dev/null 2>&1 || true
        ip link add dev "$i" type vcan >/dev/null 2>&1 || return 1
        ip link set dev "$i" mtu 72 >/dev/null 2>&1 || true  # CAN FD frames (the FD tests say if it is missing)
    fi
    iface_up "$i" || ip link set up "$i" >/dev/null 2>&1 || return 1
    iface_up "$i"
}
if ((CHECK_HOST)); then
    ensure_host_vcan vcan0 || exit 1
    ensure_host_vcan vcan1 || true
    exit 0
fi
if ((!FORCE_GUEST)) && ensure_host_vcan vcan0; then
    ensure_host_vcan vcan1 || log "note: vcan1 not available on this host (vcan0 is)"
    log "this host has vcan0: running the command directly"
    cd "$ROOT"
    start_stress
    rc=0; run_bounded "$@" || rc=$?
    stop_stress
    exit "$rc"
fi

# ---------------------------------------------------------------------------------------------------
# Guest mode. Everything below prepares (once, cached) a kernel and an initramfs, then boots QEMU.
[[ $(uname -m) == x86_64 ]] || die "the guest is x86_64 only (this host is $(uname -m))"
mkdir -p "$CACHE"
exec 9>"$CACHE/.lock"
flock 9   # one preparer at a time; released before QEMU starts

APT_UPDATED=0
apt_update_once() {
    ((APT_UPDATED)) && return 0
    log "apt-get update"
    apt-get update -qq >&2 || die "apt-get update failed"
    APT_UPDATED=1
}
apt_install() {  # packages...
    (( EUID == 0 )) || die "missing host packages ($*); run as root or install them: apt-get install --no-install-recommends $*"
    command -v apt-get >/dev/null || die "missing host packages ($*) and no apt-get to install them"
    log "installing host packages: $*"
    local i
    for i in 1 2; do
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "$@" >&2 && return 0
        apt_update_once
    done
    die "apt-get install $* failed"
}
need=()
command -v qemu-system-x86_64 >/dev/null || need+=(qemu-system-x86)
command -v modprobe >/dev/null && command -v depmod >/dev/null || need+=(kmod)
command -v dpkg-deb >/dev/null || need+=(dpkg)
command -v flock >/dev/null || need+=(util-linux)
command -v xz >/dev/null || need+=(xz-utils)   # Debian's kernel is xz-compressed (see vmlinux_from_bzimage)
((${#need[@]} == 0)) || apt_install "${need[@]}"
command -v apt-get >/dev/null || die "apt-get is needed to fetch the guest kernel and busybox"

# Candidate "name=version" of a package, from the local apt lists (no network).
apt_candidate() {  # package
    local v
    v=$(apt-cache policy "$1" 2>/dev/null | awk '$1=="Candidate:"{print $2; exit}')
    [[ -n $v && $v != "(none)" ]] && printf '%s=%s' "$1" "$v"
}
kernel_package() {  # the image package linux-image-amd64 depends on
    apt-cache depends linux-image-amd64 2>/dev/null | awk '$1=="Depends:" && $2 ~ /^linux-image-/ {print $2; exit}'
}
# Resolve "name=version", updating the apt lists once if needed; falls back to what the cache holds.
resolve() {  # kind(kernel|busybox)
    local kind=$1 pkg spec try
    for try in 1 2; do
        if [[ $kind == kernel ]]; then pkg=$(kernel_package); else pkg=busybox-static; fi
        if [[ -n $pkg ]] && spec=$(apt_candidate "$pkg"); then printf '%s' "$spec"; return 0; fi
        ((try == 1)) || break
        if [[ -s $CACHE/$kind.current ]]; then cat "$CACHE/$kind.current"; return 0; fi
        (( EUID == 0 )) && apt_update_once || break
    done
    [[ -s $CACHE/$kind.current ]] && { cat "$CACHE/$kind.current"; return 0; }
    die "cannot resolve the $kind package from apt (is this a Debian/Ubuntu host with apt lists?)"
}
fetch_deb() {  # name=version -> path of the .deb in the cache (downloaded if missing)
    local spec=$1 d="$CACHE/debs" f tmp
    mkdir -p "$d"
    f=
    for x in "$d/${spec%%=*}_"*.deb; do
        [[ -f $x && $(dpkg-deb -f "$x" Version) == "${spec#*=}" ]] && { f=$x; break; }
    done
    if [[ -z $f ]]; then
        log "downloading $spec"
        tmp=$(mktemp -d "$d/.dl.XXXXXX")
        ( cd "$tmp" && apt-get download -q -o APT::Sandbox::User=root "$spec" >&2 2>&1 ) \
            || { apt_update_once; ( cd "$tmp" && apt-get download -q -o APT::Sandbox::User=root "$spec" >&2 2>&1 ); } \
            || { rm -rf "$tmp"; die "apt-get download $spec failed"; }
        f=$(ls "$tmp"/*.deb) && mv "$tmp"/*.deb "$d/" && f="$d/$(basename "$f")"
        rm -rf "$tmp"
    fi
    printf '%s' "$f"
}

KSPEC=$(resolve kernel); printf '%s' "$KSPEC" >"$CACHE/kernel.current"
BSPEC=$(resolve busybox); printf '%s' "$BSPEC" >"$CACHE/busybox.current"
KDEB=$(fetch_deb "$KSPEC")
BDEB=$(fetch_deb "$BSPEC")

# Modules for the guest, in this order; modprobe --show-depends adds their dependencies.
MODULES=(virtio_pci 9pnet_virtio 9p virtio_console can can_raw can_bcm can_dev vcan)
OPTIONAL_MODULES=(can_isotp can_gw vxcan)

# PID 1 of the guest (busybox sh). Everything it needs to know arrives on the kernel command line.
read -r -d '' GUEST_INIT <<'EOF' || true
#!/bin/busybox sh
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
say() { echo "vcan-guest(init): $*" >/dev/console; }
bye() { sync; poweroff -f; sleep 10; }
fail() {
    say "error: $*"
    [ -c /dev/hvc0 ] && echo "vcan-guest(init): error: $*" >/dev/hvc0 2>/dev/null
    bye
}
while read -r m; do insmod "/modules/$m" || fail "insmod $m failed"; done </modules/order
job= tty=0 probe=0
for a in $(cat /proc/cmdline); do
    case $a in
        vcanguest.job=*) job=$(printf "$(echo "${a#*=}" | sed 's/../\\x&/g')") ;;
        vcanguest.tty=*) tty=${a#*=} ;;
        vcanguest.probe) probe=1 ;;
    esac
done
i=0; while [ ! -c /dev/hvc0 ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i + 1)); done
[ -c /dev/hvc0 ] || fail "no /dev/hvc0"
# Keep the console open: a tty's settings (raw: no \n -> \r\n) last only while someone holds it open.
exec 3>/dev/hvc0
stty -F /dev/hvc0 raw -echo
if [ $probe = 1 ]; then echo VCAN-GUEST-PROBE-OK >&3; bye; fi
R=/newroot
mount -t 9p -o trans=virtio,version=9p2000.L,msize=524288,cache=loose hostroot $R || fail "9p mount failed"
[ -f "$R$job/run.sh" ] || fail "no job at $job"
cwd=$(cat "$R$job/cwd")
# The guest gets a fresh /tmp; keep the working dir and the job dir visible if they live under /tmp.
keep=
for d in "$cwd" "$job"; do case $d in /tmp/*) keep="$keep $d" ;; esac; done
n=0
for d in $keep; do mkdir -p /keep/$n; mount -o bind "$R$d" /keep/$n; n=$((n + 1)); done
mount -t tmpfs -o mode=1777 tmpfs $R/tmp
n=0
for d in $keep; do mkdir -p "$R$d"; mount -o bind /keep/$n "$R$d"; n=$((n + 1)); done
mount -t proc proc $R/proc
mount -t sysfs sysfs $R/sys
mount -t devtmpfs devtmpfs $R/dev
mkdir -p $R/dev/pts $R/dev/shm
mount -t devpts -o gid=5,mode=620,ptmxmode=666 devpts $R/dev/pts
mount -t tmpfs -o mode=1777 tmpfs $R/dev/shm
mount -t tmpfs -o mode=755 tmpfs $R/run
hostname vcan-guest
ip link set lo up
for c in vcan0 vcan1; do
    ip link add dev $c type vcan || fail "ip link add dev $c type vcan failed"
    ip link set dev $c mtu 72 || fail "ip link set dev $c mtu 72 (CAN FD) failed"
    ip link set up $c || fail "ip link set up $c failed"
done
if [ "$tty" = 1 ]; then
    chroot $R /bin/bash "$job/run.sh" </dev/null >&3 2>&1 3>&-
    echo $? >/rc
else
    { chroot $R /bin/bash "$job/run.sh" </dev/null 2>&1 3>&-; echo $? >/rc; } | cat >&3
fi
cp /rc "$R$job/rc"
bye
EOF

# Decompress a bzImage into its ELF vmlinux, if the kernel has a PVH entry point QEMU can boot.
vmlinux_from_bzimage() {  # bzImage config out
    local magic dec off
    grep -q '^CONFIG_PVH=y' "$2" 2>/dev/null || return 1
    case $(grep -o '^CONFIG_KERNEL_[A-Z0-9]*=y' "$2") in
        CONFIG_KERNEL_XZ=y) magic='\xfd7zXZ\x00'; dec=(xz -dc --single-stream) ;;
        CONFIG_KERNEL_ZSTD=y) magic='\x28\xb5\x2f\xfd'; dec=(zstd -qdc) ;;
        CONFIG_KERNEL_GZIP=y) magic='\x1f\x8b\x08'; dec=(gzip -dc) ;;
        *) return 1 ;;
    esac
    command -v "${dec[0]}" >/dev/null || return 1
    off=$(LC_ALL=C grep -obUaP "$magic" "$1" | head -n1 | cut -d: -f1)
    [[ -n $off ]] || return 1
    # gzip and zstd complain about the bytes after the stream (and fail); the ELF check below decides.
    "${dec[@]}" < <(tail -c "+$((off + 1))" "$1") >"$3" 2>/dev/null || [[ ${dec[0]} != xz ]] || return 1
    [[ $(head -c4 "$3" | od -An -tx1 | tr -d ' \n') == 7f454c46 ]]   # ELF
}

# Build (once per kernel/busybox/init/module list) kernel + initramfs into the cache.
BOOT_LAYOUT=2   # bump when the build below changes
key=$(printf '%s\n' "$BOOT_LAYOUT" "$KSPEC" "$BSPEC" "${MODULES[*]}" "${OPTIONAL_MODULES[*]}" "$GUEST_INIT" | sha256sum | cut -c1-16)
BOOT="$CACHE/boot/$key"
if [[ ! -s $BOOT/initramfs.gz || ! -s $BOOT/vmlinuz ]]; then
    log "building the guest kernel + initramfs ($KSPEC, $BSPEC)"
    work=$(mktemp -d "$CACHE/.build.XXXXXX")
    trap 'rm -rf "$work"' EXIT
    dpkg-deb -x "$KDEB" "$work/k"
    dpkg-deb -x "$BDEB" "$work/bb"
    vmlinuz=$(ls "$work"/k/boot/vmlinuz-* 2>/dev/null | head -n1)
    [[ -n $vmlinuz ]] || die "no vmlinuz in $KDEB"
    kver=${vmlinuz##*/vmlinuz-}
    mdir=
    for d in "$work/k/lib/modules/$kver" "$work/k/usr/lib/modules/$kver"; do [[ -d $d ]] && mdir=$d && break; done
    [[ -n $mdir ]] || die "no modules for $kver in $KDEB"
    if [[ $mdir != "$work/k/lib/modules/$kver" ]]; then mkdir -p "$work/k/lib/modules"; ln -s "$mdir" "$work/k/lib/modules/$kver"; fi
    depmod -b "$work/k" "$kver"
    s="$work/initramfs"
    mkdir -p "$s"/{bin,dev,proc,sys,newroot,keep,modules}
    bb=$(find "$work/bb" -type f -name busybox -perm -u+x | head -n1)
    [[ -n $bb ]] || die "no busybox binary in $BDEB"
    cp "$bb" "$s/bin/busybox"
    for a in $("$s/bin/busybox" --list); do [[ $a == busybox ]] || ln -s busybox "$s/bin/$a"; done
    printf '%s\n' "$GUEST_INIT" >"$s/init"
    chmod 755 "$s/init"
    : >"$s/modules/order"
    deps=()
    for m in "${MODULES[@]}" "${OPTIONAL_MODULES[@]}"; do
        if ! out=$(modprobe -C /dev/null -d "$work/k" -S "$kver" --show-depends "$m" 2>&1); then
            [[ " ${OPTIONAL_MODULES[*]} " == *" $m "* ]] && continue
            die "module $m not found for $kver: $out"
        fi
        while read -r verb path _; do
            [[ $verb == insmod ]] || continue   # "builtin X" needs nothing
            [[ " ${deps[*]-} " == *" $path "* ]] && continue
            deps+=("$path")
            name=$(basename "$path")
            case $name in
                *.ko) cp "$path" "$s/modules/$name" ;;
                *.ko.xz) name=${name%.xz}; xz -dc "$path" >"$s/modules/$name" ;;
                *.ko.zst) name=${name%.zst}; zstd -qdc "$path" >"$s/modules/$name" ;;
                *.ko.gz) name=${name%.gz}; gzip -dc "$path" >"$s/modules/$name" ;;
                *) die "unknown module format: $path" ;;
            esac
            echo "$name" >>"$s/modules/order"
        done <<<"$out"
    done
    ( cd "$s" && find . -mindepth 1 | LC_ALL=C sort | "$s/bin/busybox" cpio -o -H newc 2>/dev/null ) | gzip -9 >"$work/initramfs.gz"
    mkdir -p "$CACHE/boot"
    rm -rf "$CACHE/boot/.$key"; mkdir "$CACHE/boot/.$key"
    # Under TCG, decompressing the bzImage takes ~5 s per boot. A kernel built with CONFIG_PVH boots
    # uncompressed (QEMU's PVH entry), so keep the decompressed ELF when that works, else the bzImage.
    if vmlinux_from_bzimage "$vmlinuz" "$work/k/boot/config-$kver" "$CACHE/boot/.$key/vmlinux"; then
        ln -s vmlinux "$CACHE/boot/.$key/vmlinuz"
    else
        rm -f "$CACHE/boot/.$key/vmlinux"
        cp "$vmlinuz" "$CACHE/boot/.$key/vmlinuz"
    fi
    mv "$work/initramfs.gz" "$CACHE/boot/.$key/"
    printf '%s\n' "$KSPEC" "$BSPEC" >"$CACHE/boot/.$key/versions"
    rm -rf "$BOOT"; mv "$CACHE/boot/.$key" "$BOOT"
    rm -rf "$work"; trap - EXIT
    # Drop older builds and packages no longer referenced.
    for d in "$CACHE"/boot/*; do [[ $d == "$BOOT" ]] || rm -rf "$d"; done
    for f in "$CACHE"/debs/*.deb; do [[ $f == "$KDEB" || $f == "$BDEB" ]] || rm -f "$f"; done
fi

QEMU=(qemu-system-x86_64 -nodefaults -no-user-config -display none -monitor none -nic none
      -no-reboot -m "${VCAN_GUEST_MEM:-2048}"
      -kernel "$BOOT/vmlinuz" -initrd "$BOOT/initramfs.gz"
      -device virtio-serial-pci -chardev stdio,id=out,signal=off -device virtconsole,chardev=out)
CMDLINE="console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init ${VCAN_GUEST_APPEND:-}"

# Accelerator: KVM if a tiny KVM boot reaches the guest's init, TCG otherwise (cached per host).
accel_args() {  # kvm|tcg
    if [[ $1 == kvm ]]; then echo "-accel kvm -cpu host -smp $(( $(nproc) > 1 ? 2 : 1 ))"
    else echo "-accel tcg -cpu max -smp 1"; fi
}
ACCEL=${VCAN_GUEST_ACCEL:-}
if [[ -z $ACCEL ]]; then
    if [[ ! -r /dev/kvm || ! -w /dev/kvm ]]; then
        ACCEL=tcg
    else
        vkey=$(printf '%s\n' "$(uname -r)" "$(qemu-system-x86_64 --version | head -n1)" "$KSPEC" | sha256sum | cut -c1-16)
        vfile="$CACHE/accel.$vkey"
        if [[ -s $vfile ]]; then
            ACCEL=$(cat "$vfile")
        else
            log "probing KVM (a boot that does not answer within 20 s means TCG)"
            pdir=$(mktemp -d "$CACHE/.probe.XXXXXX")
            # shellcheck disable=SC2046
            ( TIMEOUT=20; run_bounded "${QEMU[@]}" $(accel_args kvm) -serial "file:$pdir/serial.log" \
                  -append "$CMDLINE vcanguest.probe" >"$pdir/out" 2>"$pdir/err" ) || true
            if grep -q VCAN-GUEST-PROBE-OK "$pdir/out"; then ACCEL=kvm; else ACCEL=tcg; fi
            rm -rf "$pdir"
            echo "$ACCEL" >"$vfile.tmp" && mv "$vfile.tmp" "$vfile"
            log "accelerator: $ACCEL (cached in $vfile)"
        fi
    fi
fi
[[ $ACCEL == kvm || $ACCEL == tcg ]] || die "VCAN_GUEST_ACCEL must be kvm or tcg"

# The job: a directory on the shared filesystem with the command, its cwd and (afterwards) its rc.
mkdir -p "$CACHE/jobs"
JOB=$(mktemp -d "$CACHE/jobs/job.XXXXXX")
chmod 700 "$JOB"
cleanup_job() { [[ ${VCAN_GUEST_DEBUG:-0} == 1 ]] && log "job directory kept: $JOB" || rm -rf "$JOB"; }
trap cleanup_job EXIT
printf '%s\n' "$ROOT" >"$JOB/cwd"
TTY=0
if [[ -t 1 ]]; then
    TTY=1
    if size=$(stty size 2>/dev/null </dev/tty) && [[ $size =~ ^([0-9]+)\ ([0-9]+)$ ]]; then
        ((BASH_REMATCH[1] > 0 && BASH_REMATCH[2] > 0)) && export LINES=${BASH_REMATCH[1]} COLUMNS=${BASH_REMATCH[2]}
    fi
fi
{
    echo "# generated by scripts/vcan_guest.sh"
    ( unset PWD OLDPWD SHLVL _ 2>/dev/null; export VCAN_GUEST=1; export -p )
    printf 'cd -- %q || exit %d\n' "$ROOT" "$E_SELF"
    if ((STRESS)); then
        printf 'stress=(); for ((i = 0; i < %d; i++)); do ( while :; do :; done ) & stress+=($!); done\n' "$STRESS"
        printf 'echo "vcan-guest: stress: %d busy loops in the guest beside the command" >&2\n' "$STRESS"
        printf 'rc=0;'; printf ' %q' "$@"; printf ' || rc=$?\n'
        printf 'kill "${stress[@]}"; exit "$rc"\n'
    else
        printf 'exec'; printf ' %q' "$@"; printf '\n'
    fi
} >"$JOB/run.sh"
flock -u 9; exec 9>&-

hex=$(printf '%s' "$JOB" | od -An -v -tx1 | tr -d ' \n')
log "no SocketCAN on this host: running the command in a QEMU guest ($ACCEL)"
rc=0
# shellcheck disable=SC2046
run_bounded "${QEMU[@]}" $(accel_args "$ACCEL") -serial "file:$JOB/serial.log" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=passthrough,multidevs=remap \
    -append "$CMDLINE vcanguest.tty=$TTY vcanguest.job=$hex" || rc=$?
if ((rc == E_TIMEOUT)); then
    log "the guest run exceeded --timeout $TIMEOUT"
    exit "$E_TIMEOUT"
fi
if [[ ! -s $JOB/rc ]]; then
    log "the guest did not report an exit code (QEMU exit status $rc); guest console log:"
    tail -n 40 "$JOB/serial.log" >&2 2>/dev/null || true
    exit "$E_SELF"
fi
exit "$(cat "$JOB/rc")"
