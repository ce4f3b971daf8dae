#!/usr/bin/env bash
# CPU seconds (user + system) of a command and all its descendants (a process pool's workers, a
# fork server's children: time(1) misses those nobody waits for), from a cgroup-v1 cpuacct
# group (Linux, as root).  usage: tools/cpu_of.sh NAME cmd args...
name=$1; shift
g=/sys/fs/cgroup/cpuacct/$name
mkdir -p $g
echo 0 > $g/cpuacct.usage
w0=$(date +%s.%N)
bash -c "echo \$\$ > $g/cgroup.procs; exec \"\$@\"" _ "$@"
rc=$?
w1=$(date +%s.%N)
python3 -c "import sys; print(f'CPU {int(open(\"$g/cpuacct.usage\").read())/1e9:.1f} s  wall {$w1-$w0:.1f} s  rc $rc  load {open(\"/proc/loadavg\").read().split()[0]}')"
