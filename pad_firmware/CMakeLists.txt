# Pad firmware. Targets:
#   padfw_core   the portable core (src/ + include/), the only thing the cross build compiles
#   padfw_plant  the host port's plant model and HAL (ports/host/)
#   padfw-qemu.elf  (cross build) the core on QEMU's mps2-an385 with the plant model
#   padfw-qemu-unaligned.elf  (cross build) the same start-up doing one misaligned load: must fault
#   padfw-stm32g0.elf  (cross build) the board port for the NUCLEO-G071RB (ports/stm32g0/)
#   padfw-sim    the firmware on the plant model, Modbus RTU on a pseudo-terminal
#   padfw-bench  lockstep benchmark (cold start vs bound, power cap, fault reaction)
#   test_*       C unit tests (ctest)
#   fuzz_modbus  libFuzzer target for the frame handler (only with clang)
# Options: PADFW_SANITIZE (ASan + UBSan on host builds), PADFW_FUZZ (default: on with clang).
cmake_minimum_required(VERSION 3.20)
project(padfw C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(PADFW_SANITIZE "Build host targets with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(CMAKE_C_COMPILER_ID MATCHES "Clang")
  set(_fuzz_default ON)
else()
  set(_fuzz_default OFF)
endif()
option(PADFW_FUZZ "Build the libFuzzer target (needs clang)" ${_fuzz_default})

set(PADFW_WARNINGS -Wall -Wextra -Werror -pedantic -Wswitch-enum -Wcast-qual -Wshadow
                   -Wstrict-prototypes -Wmissing-prototypes -Wconversion -Wno-sign-conversion)

set(PADFW_CORE_SOURCES
  src/budget.c src/crc16.c src/ctrl_pi.c src/mb_rtu.c src/mb_server.c src/pad.c src/pad_cfg.c
  src/pad_err.c src/pad_regs.c src/drive.c src/safety.c src/thermistor.c src/wdog.c)

add_library(padfw_core STATIC ${PADFW_CORE_SOURCES})
target_include_directories(padfw_core PUBLIC include)
target_compile_options(padfw_core PRIVATE ${PADFW_WARNINGS})

if(CMAKE_CROSSCOMPILING)
  # Core only: link it into a stub so arm-none-eabi-size reports what a board would carry.
  target_compile_options(padfw_core PRIVATE -ffreestanding -ffunction-sections -fdata-sections)
  add_executable(padfw_size.elf cross/size_stub.c)
  target_compile_options(padfw_size.elf PRIVATE ${PADFW_WARNINGS} -ffreestanding)
  target_link_libraries(padfw_size.elf padfw_core m)
  target_link_options(padfw_size.elf PRIVATE -Wl,--gc-sections -specs=nano.specs -specs=nosys.specs
                      -Wl,-Map=padfw_size.map)
  add_custom_target(padfw_size
    COMMAND ${CMAKE_SIZE} --format=berkeley $<TARGET_FILE:padfw_size.elf>
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/cross/report_size.sh ${CMAKE_SIZE} $<TARGET_FILE:padfw_size.elf>
    DEPENDS padfw_size.elf
    COMMENT "pad firmware core on Cortex-M0+ (-Os):")

  # A bare-metal image of the core: sources, include dirs, linker script (ports/<port>/).
  function(padfw_cross_image name ld)
    cmake_parse_arguments(img "" "" "SOURCES;INCLUDES" ${ARGN})
    add_executable(${name}.elf ${img_SOURCES})
    target_include_directories(${name}.elf PRIVATE ${img_INCLUDES})
    target_compile_options(${name}.elf PRIVATE ${PADFW_WARNINGS} -ffreestanding -ffunction-sections
                           -fdata-sections)
    target_link_libraries(${name}.elf padfw_core m)
    target_link_options(${name}.elf PRIVATE -nostartfiles -T${CMAKE_CURRENT_SOURCE_DIR}/${ld} -Wl,--gc-sections
                        -specs=nano.specs -specs=nosys.specs -Wl,-Map=${name}.map)
    set_target_properties(${name}.elf PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${ld})
  endfunction()

  # The same core library on QEMU's mps2-an385 with the plant model (ports/qemu_mps2/).
  padfw_cross_image(padfw-qemu ports/qemu_mps2/mps2_an385.ld
    SOURCES ports/qemu_mps2/startup.c ports/qemu_mps2/qemu_port.c ports/qemu_mps2/qemu_diag.c ports/host/plant.c
            ports/host/sim_regs.c
    INCLUDES ports/host ports/qemu_mps2)
  # Same start-up and linker script, one misaligned load in main(): it must hard-fault
  # (tests/pad_firmware/test_qemu_alignment.py).
  padfw_cross_image(padfw-qemu-unaligned ports/qemu_mps2/mps2_an385.ld
    SOURCES ports/qemu_mps2/startup.c ports/qemu_mps2/qemu_diag.c ports/qemu_mps2/unaligned_probe.c
    INCLUDES ports/qemu_mps2)

  # The board port: NUCLEO-G071RB (ports/stm32g0/). Its size line follows the core's.
  padfw_cross_image(padfw-stm32g0 ports/stm32g0/stm32g071rb.ld
    SOURCES ports/stm32g0/startup.c ports/stm32g0/stm32g0_config.c ports/stm32g0/stm32g0_port.c
    INCLUDES ports/stm32g0)
  add_custom_command(TARGET padfw_size POST_BUILD
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/cross/report_size.sh ${CMAKE_SIZE} $<TARGET_FILE:padfw-stm32g0.elf>
            "padfw-stm32g0.elf (STM32G071RB port)" 128 36 VERBATIM)
  add_dependencies(padfw_size padfw-stm32g0.elf)
  return()
endif()

target_link_libraries(padfw_core PUBLIC m)
if(PADFW_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  # add_compile_options only affects targets defined after it: rebuild the core flags too.
  target_compile_options(padfw_core PRIVATE -fsanitize=address,undefined -fno-sanitize-recover=all
                         -fno-omit-frame-pointer)
endif()

add_library(padfw_plant STATIC ports/host/plant.c ports/host/host_hal.c ports/host/sim_regs.c)
target_include_directories(padfw_plant PUBLIC ports/host)
target_link_libraries(padfw_plant PUBLIC padfw_core m)
target_compile_options(padfw_plant PRIVATE ${PADFW_WARNINGS})
target_compile_definitions(padfw_plant PRIVATE _POSIX_C_SOURCE=200809L)

add_executable(padfw-sim ports/host/padfw_sim.c)
target_link_libraries(padfw-sim padfw_plant)
target_compile_options(padfw-sim PRIVATE ${PADFW_WARNINGS})
target_compile_definitions(padfw-sim PRIVATE _GNU_SOURCE)

add_executable(padfw-bench ports/host/padfw_bench.c)
target_link_libraries(padfw-bench padfw_plant)
target_compile_options(padfw-bench PRIVATE ${PADFW_WARNINGS})

enable_testing()
foreach(t thermistor crc ctrl budget_property faults modbus_frames)
  add_executable(test_${t} tests/test_${t}.c)
  target_link_libraries(test_${t} padfw_plant)
  target_compile_options(test_${t} PRIVATE ${PADFW_WARNINGS})
  add_test(NAME ${t} COMMAND test_${t})
endforeach()

# The STM32G0 port's peripheral set-up against a fake register file (RAM structs).
add_executable(test_stm32g0_config tests/test_stm32g0_config.c ports/stm32g0/stm32g0_config.c)
target_include_directories(test_stm32g0_config PRIVATE ports/stm32g0 tests)
target_compile_definitions(test_stm32g0_config PRIVATE STM32G0_FAKE_REGS)
target_link_libraries(test_stm32g0_config padfw_core m)
target_compile_options(test_stm32g0_config PRIVATE ${PADFW_WARNINGS})
add_test(NAME stm32g0_config COMMAND test_stm32g0_config)

if(PADFW_FUZZ AND CMAKE_C_COMPILER_ID MATCHES "Clang")
  add_executable(fuzz_modbus tests/fuzz_modbus.c ${PADFW_CORE_SOURCES})
  target_include_directories(fuzz_modbus PRIVATE include)
  target_compile_options(fuzz_modbus PRIVATE ${PADFW_WARNINGS} -fsanitize=fuzzer,address,undefined
                         -fno-sanitize-recover=all)
  target_link_options(fuzz_modbus PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_modbus m)
endif()
