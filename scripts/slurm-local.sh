#!/usr/bin/env bash
# A real single-node Slurm on this machine, for tests: Debian's slurm-wlm + munge, no accounting
# database (squeue answers job states), ProctrackType=proctrack/pgid, one partition holding this
# node with its real CPUs and memory (`slurmd -C`).
#
#   sudo scripts/slurm-local.sh up       # install if needed, write the config, start the daemons,
#                                        # wait until `sinfo` shows the node idle
#   sudo scripts/slurm-local.sh status   # what runs (pids it started, sinfo)
#   sudo scripts/slurm-local.sh down     # cancel the jobs, stop ONLY the daemons `up` started
#
# State (pid files, logs, spool) lives in $ICRCAGE_SLURM_DIR (default /var/tmp/icrcage-slurm); the
# config goes to /etc/slurm/slurm.conf (where the Slurm commands look for it), written only when
# that file is absent or was written by this script, and removed again by `down`. A munged that is
# already running is used as it is and left running. Partition: $ICRCAGE_SLURM_PARTITION (default
# "local").
#
# Exit status: 0 ok; 2 not root; 3 the packages cannot be installed (apt-get missing or failing);
# 4 this machine has a Slurm of its own (a config or daemons not from this script); 1 anything else. Errors are one line on stderr, prefixed "slurm-local:".
set -uo pipefail

STATE=${ICRCAGE_SLURM_DIR:-/var/tmp/icrcage-slurm}
PARTITION=${ICRCAGE_SLURM_PARTITION:-local}
CONF=/etc/slurm/slurm.conf
MARKER="# written by icrcage scripts/slurm-local.sh"
WAIT_S=${ICRCAGE_SLURM_WAIT_S:-60}

die() { # die <status> <message>
    echo "slurm-local: $2" >&2
    exit "$1"
}

need_root() {
    [[ $(id -u) -eq 0 ]] || die 2 "must run as root (it installs slurm-wlm/munge and starts slurmctld, slurmd, munged)"
}

have_slurm() {
    local c
    for c in slurmctld slurmd sinfo sbatch squeue scontrol munged munge unmunge; do
        command -v "$c" >/dev/null 2>&1 || return 1
    done
}

install_packages() {
    have_slurm && return 0
    command -v apt-get >/dev/null 2>&1 || die 3 "slurm is not installed and there is no apt-get to install slurm-wlm munge"
    mkdir -p "$STATE"
    local log=$STATE/apt.log policy=/usr/sbin/policy-rc.d own_policy=0
    # keep the packages' init scripts from starting daemons we would not own
    if [[ ! -e $policy ]]; then
        printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && own_policy=1
    fi
    echo "slurm-local: installing slurm-wlm munge (apt-get; log $log)"
    local pkgs=(slurm-wlm munge) ok=0
    export DEBIAN_FRONTEND=noninteractive
    if apt-get install -y -q --no-install-recommends "${pkgs[@]}" >"$log" 2>&1; then
        ok=1
    elif apt-get update -q >>"$log" 2>&1 \
        && apt-get install -y -q --no-install-recommends "${pkgs[@]}" >>"$log" 2>&1; then
        ok=1
    fi
    [[ $own_policy -eq 1 ]] && rm -f "$policy"
    [[ $ok -eq 1 ]] || die 3 "apt-get install slurm-wlm munge failed: $(grep -E '^(E|Err):' "$log" | tail -1 || echo "see $log")"
    have_slurm || die 3 "slurm-wlm/munge installed but a command is missing (slurmctld, slurmd, sinfo, sbatch, squeue, munged)"
}

alive() { # alive <pidfile> <command name>: the pid in the file runs that command
    local pid
    [[ -s $1 ]] || return 1
    pid=$(<"$1")
    [[ $pid =~ ^[0-9]+$ ]] || return 1
    [[ -r /proc/$pid/comm && $(</proc/$pid/comm) == "$2" ]]
}

munge_works() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

start_munge() {
    if munge_works; then
        echo "slurm-local: munged already running; using it (not ours, left running)"
        return 0
    fi
    local key=/etc/munge/munge.key
    if [[ ! -s $key ]]; then
        mkdir -p /etc/munge
        dd if=/dev/urandom of="$key" bs=1 count=1024 status=none || die 1 "cannot write $key"
    fi
    install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
    install -d -o munge -g munge -m 0755 /run/munge
    chown munge:munge "$key" && chmod 0400 "$key"
    runuser -u munge -- munged --pid-file=/run/munge/munged.pid \
        --log-file=/var/log/munge/munged.log >"$STATE/munged.out" 2>&1 \
        || die 1 "munged did not start: $(tail -1 "$STATE/munged.out")"
    local i
    for i in $(seq 50); do
        munge_works && break
        sleep 0.1
    done
    munge_works || die 1 "munged started but munge -n | unmunge fails (see /var/log/munge/munged.log)"
    cp /run/munge/munged.pid "$STATE/munged.pid"
}

write_conf() {
    if [[ -e $CONF ]] && ! grep -qF "$MARKER" "$CONF"; then
        die 4 "$CONF exists and was not written by this script; not touching it"
    fi
    local node host mem cpus
    node=$(slurmd -C 2>/dev/null | head -1)
    [[ $node == NodeName=* ]] || die 1 "slurmd -C does not describe this node"
    host=$(hostname -s)
    mkdir -p /etc/slurm "$STATE/ctld" "$STATE/d"
    cat >"$CONF" <<EOF
$MARKER: a single-node test cluster (removed by 'down')
ClusterName=icrcage
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/pgid
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=1000
# no accounting: finished jobs stay visible to squeue for an hour (the executor polls squeue)
MinJobAge=3600
ReturnToService=2
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=30
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=$PARTITION Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
}

node_state() { sinfo -h -N -p "$PARTITION" -o %t 2>/dev/null | head -1; }

up() {
    need_root
    install_packages
    mkdir -p "$STATE"
    if alive "$STATE/slurmctld.pid" slurmctld && alive "$STATE/slurmd.pid" slurmd \
        && [[ $(node_state) == idle || $(node_state) == mix || $(node_state) == alloc ]]; then
        echo "slurm-local: already up (partition $PARTITION: $(node_state))"
        return 0
    fi
    if pgrep -x slurmctld >/dev/null || pgrep -x slurmd >/dev/null; then
        alive "$STATE/slurmctld.pid" slurmctld || alive "$STATE/slurmd.pid" slurmd \
            || die 4 "a slurmctld or slurmd not started by this script is running; stop it first"
        stop_daemons
    fi
    start_munge
    write_conf
    rm -f "$STATE"/slurmctld.log "$STATE"/slurmd.log
    # -c: start from a clean state (no jobs or node states of an earlier run)
    slurmctld -c >"$STATE/slurmctld.out" 2>&1 || die 1 "slurmctld did not start: $(tail -1 "$STATE/slurmctld.out")"
    slurmd >"$STATE/slurmd.out" 2>&1 || die 1 "slurmd did not start: $(tail -1 "$STATE/slurmd.out")"
    local i state=""
    for i in $(seq $((WAIT_S * 2))); do
        state=$(node_state)
        [[ $state == idle ]] && break
        if [[ $state == inval* || $state == drain* ]]; then
            die 1 "node is '$state': $(grep -iE 'error|reason' "$STATE"/slurm*.log | tail -1)"
        fi
        sleep 0.5
    done
    if [[ $state != idle ]]; then
        die 1 "node not idle after ${WAIT_S}s (state '${state:-none}'; logs in $STATE): $(grep -ih error "$STATE"/slurm*.log | tail -1)"
    fi
    echo "slurm-local: up: partition $PARTITION, node $(hostname -s) idle ($(sed -n 's/.*\(CPUs=[0-9]*\).*\(RealMemory=[0-9]*\).*/\1 \2/p' "$CONF"))"
}

stop_one() { # stop_one <pidfile> <command name>
    local f=$1 name=$2 pid i
    if alive "$f" "$name"; then
        pid=$(<"$f")
        kill -TERM "$pid" 2>/dev/null
        for i in $(seq 100); do
            [[ -e /proc/$pid ]] || break
            sleep 0.1
        done
        [[ -e /proc/$pid ]] && kill -KILL "$pid" 2>/dev/null
        echo "slurm-local: stopped $name ($pid)"
    fi
    rm -f "$f"
}

stop_daemons() {
    if alive "$STATE/slurmctld.pid" slurmctld; then
        local jobs
        jobs=$(squeue -h -o %i 2>/dev/null | tr '\n' ' ')
        [[ -n ${jobs// /} ]] && scancel $jobs 2>/dev/null && sleep 1
    fi
    stop_one "$STATE/slurmd.pid" slurmd
    stop_one "$STATE/slurmctld.pid" slurmctld
}

down() {
    need_root
    stop_daemons
    stop_one "$STATE/munged.pid" munged
    if [[ -e $CONF ]] && grep -qF "$MARKER" "$CONF"; then
        rm -f "$CONF"
    fi
    echo "slurm-local: down"
}

status() {
    local name
    for name in munged slurmctld slurmd; do
        if alive "$STATE/$name.pid" "$name"; then
            echo "$name: running ($(<"$STATE/$name.pid"), started by this script)"
        else
            echo "$name: not started by this script"
        fi
    done
    command -v sinfo >/dev/null 2>&1 && sinfo 2>&1
}

case ${1:-} in
up) up ;;
down) down ;;
status) status ;;
*)
    echo "usage: $0 up|down|status" >&2
    exit 64
    ;;
esac
