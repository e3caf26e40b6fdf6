#!/bin/sh
# flash = text + data (initialised data is stored in flash), RAM = data + bss (static only).
# Usage: report_size.sh SIZE_TOOL ELF [LABEL FLASH_KIB RAM_KIB]; the default is the core's
# budget on a small Cortex-M0+ (32 KiB flash, 4 KiB RAM).
set -eu
label="${3:-pad firmware core (Cortex-M0+, -Os)}"
"$1" --format=berkeley "$2" | awk -v label="$label" -v fk="${4:-32}" -v rk="${5:-4}" 'NR == 2 {
  flash = $1 + $2; ram = $2 + $3;
  printf "%s: flash %d B (%.1f KiB of %d KiB), static RAM %d B (%.2f KiB of %d KiB)\n", label, flash, flash / 1024, fk, ram, ram / 1024, rk;
  if (flash > fk * 1024 || ram > rk * 1024) { print "size budget EXCEEDED"; exit 1 }
}'
