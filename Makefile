# Quick start: `make run` (the main job on the built-in default vehicle) and `make test`.
# Both install missing Debian packages first (scripts/install-deps.sh, as root).
BUILD ?= build
JOBS  ?= 2
OUT   ?= ctba-report
FUZZ_SECONDS ?= 60
PREFIX ?= /usr/local

.PHONY: all deps build run test valgrind asan fuzz bench bench-serve install clean

all: build

deps:
	@sh scripts/install-deps.sh

build: deps
	@cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release -DCTBA_WERROR=ON >/dev/null
	@cmake --build $(BUILD) -j $(JOBS)

run: build
	@$(BUILD)/ctba report --out $(OUT)

test: build
	@cd $(BUILD) && ctest --output-on-failure -j $(JOBS)
	@sh scripts/valgrind-tests.sh $(BUILD)
	@$(MAKE) --no-print-directory asan
	@$(MAKE) --no-print-directory fuzz

valgrind: build
	@sh scripts/valgrind-tests.sh $(BUILD)

asan: deps
	@cmake -S . -B $(BUILD)-asan -DCMAKE_BUILD_TYPE=Debug -DCTBA_SANITIZE=ON >/dev/null
	@cmake --build $(BUILD)-asan -j $(JOBS)
	@cd $(BUILD)-asan && ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/scripts/lsan.supp ctest --output-on-failure -j $(JOBS) -LE slow

fuzz: deps
	@CC=clang cmake -S . -B $(BUILD)-fuzz -DCMAKE_BUILD_TYPE=Debug -DCTBA_FUZZ=ON >/dev/null
	@cmake --build $(BUILD)-fuzz -j $(JOBS) --target fuzz_parser
	@mkdir -p $(BUILD)-fuzz/corpus
	@LSAN_OPTIONS=suppressions=$(CURDIR)/scripts/lsan.supp $(BUILD)-fuzz/fuzz_parser -max_total_time=$(FUZZ_SECONDS) -max_len=4096 \
	  -artifact_prefix=$(BUILD)-fuzz/ $(BUILD)-fuzz/corpus examples model >/dev/null 2>$(BUILD)-fuzz/fuzz.log \
	  || (tail -40 $(BUILD)-fuzz/fuzz.log; exit 1)
	@echo "fuzz: the parser ran $(FUZZ_SECONDS) s without a failure"

# bg, ctba, the libraries (libbg.a, libbgcli.a), include/bg.h, include/bg_cli.h and the man pages
install: build
	@cmake --install $(BUILD) --prefix $(PREFIX)

bench: build
	@sh bench/run.sh $(BUILD)

# ctba serve: evaluation reused vs rebuilt, 8 HTTP clients at once, slider-to-redraw in Chromium
bench-serve: build
	@$(BUILD)/bench_serve $(BUILD)/ctba
	@node bench/serve_page.js $(BUILD)/ctba $(BUILD)/web/node_modules

clean:
	rm -rf $(BUILD) $(BUILD)-asan $(BUILD)-fuzz
