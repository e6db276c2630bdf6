# firmware/Makefile - the controller firmware: application layer (src/), host HAL (host/)
# and the generated core (generated/, from `lce-codegen --out firmware/generated`).
# GENERATED=DIR builds against another export (`lce-codegen --config my_robot.toml --out DIR`;
# a relative DIR is taken from firmware/), e.g. make -C firmware host m4 GENERATED=$PWD/my_core
#
#   make host    shared library for the host (what lce_ctrl.firmware loads; it holds the fuzz driver's entry points)
#   make fuzz    ASan + UBSan fuzz driver, 1e6 streams   (FUZZ_N=..., FUZZ_SEED=...)
#   make m4      Cortex-M4F objects and the text/data/bss size report
#   make qemu-selftest  lce_core_selftest() on QEMU's Cortex-M4F board (mps2-an386); exit 1 on other bits
#   make int16   firmware/src checked with a 16-bit int and 32-bit long (clang's MSP430 target), warning-free
#   make port    the F28335 board port (port/f28335) against its register model: strict gcc, and a 16-bit int (clang MSP430)
#   make c2000   prints the TI C2000 (cl2000) command for the TMS320F28335 with the board port (not run here)
#   make help    this list
BUILD ?= build
GENERATED ?= generated
CC ?= gcc
ARMCC ?= arm-none-eabi-gcc
# the first clang on PATH (Debian's clang package installs only clang-NN on some releases); make CLANG=... to choose
CLANG ?= $(or $(firstword $(foreach c,clang clang-20 clang-19 clang-18 clang-17 clang-16 clang-15 clang-14,$(shell command -v $(c) 2>/dev/null))),clang)
ARMSIZE ?= arm-none-eabi-size
QEMU ?= qemu-system-arm
FUZZ_N ?= 1000000
FUZZ_SEED ?= 1

STRICT := -std=c99 -Wall -Wextra -Wpedantic -Wdouble-promotion -Wconversion -Werror -ffp-contract=off -fno-fast-math
# SPEC 5's gcc flags for float-only C (clang, the int16 check's compiler, has no -fsingle-precision-constant;
# every literal carries its f suffix anyway, which the tests check)
GCC_STRICT := $(STRICT) -Werror=double-promotion -fsingle-precision-constant
INC := -Isrc -Ihost -I$(GENERATED)
APP := $(wildcard src/*.c) $(GENERATED)/lce_core.c $(GENERATED)/lce_math.c $(GENERATED)/lce_core_selftest.c
HOST := host/fw_hal_host.c host/fw_host.c host/fw_host_app.c host/fw_fuzz.c
PARSERS := src/fw_bytes.c src/fw_can.c src/fw_modbus.c src/fw_vision.c host/fw_fuzz.c
M4FLAGS := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2 -ffunction-sections -fdata-sections

# TI C2000 v22 (EABI) for the F28335; float only, strict FP mode (no FMA/relaxed reordering).
# C2000Ware's F2833x device support is COFF-ABI as shipped: port/f28335/README.md (Build) says what to adapt
CL2000 ?= cl2000
C2000FLAGS := -v28 -ml -mt --float_support=fpu32 --fp_mode=strict --float_operations_allowed=32 \
	--abi=eabi -O2 --c99 --diag_warning=225 --display_error_number --emit_warnings_as_errors

.PHONY: all host fuzz m4 int16 port qemu-selftest c2000 clean help
all: host m4

$(BUILD):
	mkdir -p $(BUILD)

host: | $(BUILD)
	$(CC) $(GCC_STRICT) -O2 -fPIC -shared -DFW_HOST_COUNTERS $(INC) -o $(BUILD)/liblce_firmware.so $(APP) $(HOST)

fuzz: | $(BUILD)
	$(CC) $(GCC_STRICT) -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -DFW_FUZZ_MAIN $(INC) \
		-o $(BUILD)/fw_fuzz $(PARSERS)
	$(BUILD)/fw_fuzz $(FUZZ_N) $(FUZZ_SEED)

# the whole target firmware: application layer + core (the board port, port/f28335, is for the C28x only)
m4: | $(BUILD)
	@for f in $(APP); do $(ARMCC) $(GCC_STRICT) $(M4FLAGS) $(INC) -c $$f -o $(BUILD)/m4_$$(basename $$f .c).o || exit 1; done
	@$(ARMSIZE) $(BUILD)/m4_*.o | awk 'NR == 1 {print "object text data bss"} NR > 1 {t += $$1; d += $$2; b += $$3; \
		n = split($$6, p, "/"); print p[n], $$1, $$2, $$3} END {print "total", t, d, b}' | column -t

# int is 16 bits on the C28x: the host build (32-bit int) does not see a uint16_t shifted by 16 before its cast
int16:
	$(CLANG) --target=msp430 -ffreestanding -fsyntax-only $(STRICT) -Isrc -I$(GENERATED) $(wildcard src/*.c) $(wildcard $(GENERATED)/*.c)

# the board port compiled against its register model (the behaviour: tests/test_firmware_port_f28335.py)
PORT := port/f28335
PORTINC := -I$(PORT) -I$(PORT)/model -Isrc -I$(GENERATED)
port:
	$(CC) $(GCC_STRICT) -ffreestanding -fsyntax-only -DFW_PORT_REG_MODEL $(PORTINC) $(PORT)/fw_port_f28335.c \
		$(PORT)/model/f28335_model.c $(PORT)/main_f28335.c
	$(CLANG) --target=msp430 -ffreestanding -fsyntax-only $(STRICT) -DFW_PORT_REG_MODEL $(PORTINC) \
		$(PORT)/fw_port_f28335.c $(PORT)/model/f28335_model.c $(PORT)/main_f28335.c

# bare metal on the emulated Cortex-M4F: start-up and semihosting in qemu/ (lce_ctrl/firmware/qemu_m4.py runs the same)
qemu-selftest: | $(BUILD)
	$(ARMCC) $(GCC_STRICT) $(M4FLAGS) -ffreestanding -nostdlib -nostartfiles -T qemu/m4_qemu.ld -Iqemu -I$(GENERATED) \
		qemu/m4_start.c qemu/m4_selftest_main.c $(GENERATED)/lce_core.c $(GENERATED)/lce_math.c $(GENERATED)/lce_core_selftest.c \
		-lgcc -o $(BUILD)/m4_selftest.elf
	$(QEMU) -M mps2-an386 -nographic -monitor none -serial none -semihosting-config enable=on,target=native \
		-kernel $(BUILD)/m4_selftest.elf

c2000:
	@echo "$(CL2000) $(C2000FLAGS) -Isrc -I$(GENERATED) -I$(PORT) -I<C2000Ware>/device_support/f2833x/headers/include \\"
	@echo "    -I<C2000Ware>/device_support/f2833x/common/include $(APP) $(PORT)/fw_port_f28335.c $(PORT)/main_f28335.c \\"
	@echo "    <C2000Ware device support files: $(PORT)/README.md> \\"
	@echo "    -z -l F28335.cmd -l DSP2833x_Headers_nonBIOS.cmd -l rts2800_fpu32_eabi.lib -o lce_fw.out"

# the targets, as the header above lists them
help:
	@sed -n 's/^#   make /  make /p' $(firstword $(MAKEFILE_LIST))

clean:
	rm -rf $(BUILD)
