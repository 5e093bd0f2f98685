# The C direction subscriber, built against zenoh-pico (https://github.com/eclipse-zenoh/zenoh-pico).
#
#   make ZENOH_PICO_SRC=/abs/path/zenoh-pico-1.9.0.tar.gz     # or an extracted source folder
#
# Everything is written under build/ (BUILD=DIR to change): the zenoh-pico source is
# unpacked (or copied) to build/zenoh-pico-src, because its cmake run writes generated
# headers into the source tree; zenoh-pico is built there as a static library; the program
# ends up at build/direction_sub. Needs a C11 compiler, cmake and tar.
#
# FRAG_MAX_SIZE: the largest message zenoh-pico reassembles from fragments. Its own default
# (4096) is below the 65536-byte limit of a Direction payload, so we raise it (README.md).

ZENOH_PICO_SRC ?=
BUILD ?= build
FRAG_MAX_SIZE ?= 69632
CC ?= cc
CFLAGS ?= -O2 -g
CMAKE ?= cmake

ZP_SRC := $(BUILD)/zenoh-pico-src
ZP_BUILD := $(BUILD)/zenoh-pico
ZP_LIB := $(ZP_BUILD)/lib/libzenohpico.a
# zenoh-pico's headers need the platform defines its cmake target would pass.
ZP_DEFINES := -DZENOH_LINUX -DZENOH_C_STANDARD=11 -DZENOH_COMPILER_GCC

.PHONY: all clean FORCE
all: $(BUILD)/direction_sub

$(BUILD)/direction_sub: direction_sub.c stereonav_direction.h $(ZP_LIB)
	$(CC) -std=c11 -Wall -Wextra $(CFLAGS) $(ZP_DEFINES) -I$(ZP_SRC)/include \
	    -o $@ direction_sub.c $(ZP_LIB) -lpthread

# Rebuild zenoh-pico when the source or the fragment limit changes (without ZENOH_PICO_SRC:
# keep the zenoh-pico already built).
$(BUILD)/zenoh-pico.conf: FORCE
	@mkdir -p $(BUILD); \
	if [ -z "$(ZENOH_PICO_SRC)" ]; then \
	    [ -f $@ ] && exit 0; \
	    echo "set ZENOH_PICO_SRC=/path/to/zenoh-pico-1.9.0.tar.gz (or an extracted folder)" >&2; \
	    exit 2; \
	fi; \
	if [ ! -e "$(ZENOH_PICO_SRC)" ]; then \
	    echo "ZENOH_PICO_SRC=$(ZENOH_PICO_SRC): no such file or folder (a relative path is" \
	         "taken from $(CURDIR); give an absolute one)" >&2; \
	    exit 2; \
	fi; \
	echo "$(abspath $(ZENOH_PICO_SRC)) FRAG_MAX_SIZE=$(FRAG_MAX_SIZE)" > $@.new; \
	if cmp -s $@.new $@; then rm $@.new; else mv $@.new $@; fi

$(ZP_SRC)/CMakeLists.txt: $(BUILD)/zenoh-pico.conf
	rm -rf $(ZP_SRC) $(ZP_BUILD)
	mkdir -p $(ZP_SRC)
	if [ -d "$(ZENOH_PICO_SRC)" ]; then cp -R "$(ZENOH_PICO_SRC)"/. $(ZP_SRC)/; \
	else tar -xzf "$(ZENOH_PICO_SRC)" -C $(ZP_SRC) --strip-components=1; fi
	chmod -R u+w $(ZP_SRC)
	test -f $@ && touch $@

$(ZP_LIB): $(ZP_SRC)/CMakeLists.txt
	CC="$(CC)" $(CMAKE) -S $(ZP_SRC) -B $(ZP_BUILD) -DCMAKE_BUILD_TYPE=Release -DBUILD_SHARED_LIBS=OFF \
	    -DBUILD_TESTING=OFF -DBUILD_EXAMPLES=OFF -DFRAG_MAX_SIZE=$(FRAG_MAX_SIZE) >/dev/null
	$(CMAKE) --build $(ZP_BUILD) -j2 >/dev/null
	test -f $@ && touch $@

clean:
	rm -rf $(BUILD)
