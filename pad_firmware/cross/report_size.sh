#!/bin/sh
# flash = text + data (initialised data is stored in flash), RAM = data + bss (static only).
set -eu
"$1" --format=berkeley "$2" | awk 'NR == 2 {
  flash = $1 + $2; ram = $2 + $3;
  printf "pad firmware core (Cortex-M0+, -Os): flash %d B (%.1f KiB of 32 KiB), static RAM %d B (%.2f KiB of 4 KiB)\n", flash, flash / 1024, ram, ram / 1024;
  if (flash > 32768 || ram > 4096) { print "size budget EXCEEDED"; exit 1 }
}'
