cmake_minimum_required(VERSION 3.18)
project(ctba VERSION 0.1.0 LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(CTBA_WERROR "Treat warnings as errors" OFF)
option(CTBA_SANITIZE "Build with ASan + UBSan" OFF)
option(CTBA_FUZZ "Build the libFuzzer parser target (clang)" OFF)

# -Wno-missing-field-initializers: a positional initialiser of a struct that later grew fields
# (bg_sim_opts) zeroes the new ones, which is their default.
add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter -Wno-missing-field-initializers)
add_compile_definitions(_POSIX_C_SOURCE=200809L)
if(CTBA_WERROR)
  add_compile_options(-Werror)
endif()
if(CTBA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(UDUNITS REQUIRED IMPORTED_TARGET udunits)
pkg_check_modules(LAPACKE REQUIRED IMPORTED_TARGET lapacke)
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)
pkg_check_modules(MATIO REQUIRED IMPORTED_TARGET matio)
pkg_check_modules(CMOCKA REQUIRED IMPORTED_TARGET cmocka)
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(MHD REQUIRED IMPORTED_TARGET libmicrohttpd)
find_package(Threads REQUIRED)
find_program(NPM npm REQUIRED)
find_library(SUN_CVODE sundials_cvode REQUIRED)
find_library(SUN_KINSOL sundials_kinsol REQUIRED)
find_library(SUN_NVEC sundials_nvecserial REQUIRED)
find_library(SUN_LSDENSE sundials_sunlinsoldense REQUIRED)
find_library(SUN_MATDENSE sundials_sunmatrixdense REQUIRED)
find_library(LAPACK_LIB lapack REQUIRED)

# ---- the bond-graph engine (library + bg command) -------------------------------------
# Only what include/bg.h marks BG_API is exported; the rest of the library is hidden.
file(GLOB BG_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.c)
list(FILTER BG_SOURCES EXCLUDE REGEX ".*/bg_main\\.c$")
add_library(bgengine STATIC ${BG_SOURCES})
set_target_properties(bgengine PROPERTIES C_VISIBILITY_PRESET hidden OUTPUT_NAME bg)
target_include_directories(bgengine PUBLIC ${CMAKE_SOURCE_DIR}/include PRIVATE ${CMAKE_SOURCE_DIR}/src)
target_link_libraries(bgengine PUBLIC PkgConfig::UDUNITS PkgConfig::LAPACKE ${LAPACK_LIB}
  ${SUN_CVODE} ${SUN_KINSOL} ${SUN_LSDENSE} ${SUN_MATDENSE} ${SUN_NVEC} m)

# ---- the command-line support layer (include/bg_cli.h), shared by bg and ctba ---------------
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/cli/*.c)
add_library(bgcli STATIC ${CLI_SOURCES})
set_target_properties(bgcli PROPERTIES C_VISIBILITY_PRESET hidden OUTPUT_NAME bgcli)
target_include_directories(bgcli PUBLIC ${CMAKE_SOURCE_DIR}/include)
target_compile_definitions(bgcli PRIVATE BG_VERSION="${PROJECT_VERSION}")
target_link_libraries(bgcli PUBLIC bgengine PkgConfig::JANSSON)

add_executable(bg ${CMAKE_SOURCE_DIR}/src/bg_main.c)
target_link_libraries(bg PRIVATE bgcli)

# ---- the CTBA application (ctba command) ----------------------------------------------
# The application sees only the public headers (include/) and its own (app/).
# The vehicle's .bg files are embedded in the binary so every command works with no file.
file(GLOB CTBA_MODEL_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/model/*.bg)
set(EMBED_C ${CMAKE_BINARY_DIR}/ctba_embedded_models.c)
add_custom_command(OUTPUT ${EMBED_C}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EMBED_C} -DDIR=${CMAKE_SOURCE_DIR}/model -P ${CMAKE_SOURCE_DIR}/scripts/embed.cmake
  DEPENDS ${CTBA_MODEL_FILES} ${CMAKE_SOURCE_DIR}/scripts/embed.cmake
  COMMENT "Embedding vehicle model files")
# The design page of `ctba serve` (web/): its plotting library comes from npm (web/package.json,
# web/package-lock.json; `npm ci` in the build folder, offline from npm's cache once it has run),
# and the page is embedded in the binary like the model files.
set(WEB_BUILD ${CMAKE_BINARY_DIR}/web)
set(WEB_STAMP ${WEB_BUILD}/node_modules/.package-lock.json)
add_custom_command(OUTPUT ${WEB_STAMP}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${WEB_BUILD}
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_SOURCE_DIR}/web/package.json ${CMAKE_SOURCE_DIR}/web/package-lock.json ${WEB_BUILD}/
  COMMAND ${CMAKE_COMMAND} -E chdir ${WEB_BUILD} ${NPM} ci --prefer-offline --no-audit --no-fund --loglevel=error
  DEPENDS ${CMAKE_SOURCE_DIR}/web/package.json ${CMAKE_SOURCE_DIR}/web/package-lock.json
  COMMENT "Installing the design page's npm packages (npm ci)")
file(GLOB CTBA_WEB_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/web/src/*)
set(EMBED_WEB_C ${CMAKE_BINARY_DIR}/ctba_embedded_web.c)
add_custom_command(OUTPUT ${EMBED_WEB_C}
  COMMAND ${CMAKE_COMMAND} -DOUT=${EMBED_WEB_C} -DSRC=${CMAKE_SOURCE_DIR}/web/src
          -DVENDOR=${WEB_BUILD}/node_modules/uplot/dist -P ${CMAKE_SOURCE_DIR}/scripts/embed_web.cmake
  DEPENDS ${CTBA_WEB_FILES} ${WEB_STAMP} ${CMAKE_SOURCE_DIR}/scripts/embed_web.cmake
  COMMENT "Embedding the design page")
file(GLOB CTBA_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/app/*.c)
list(FILTER CTBA_SOURCES EXCLUDE REGEX ".*/ctba_main\\.c$")
add_library(ctbaapp STATIC ${CTBA_SOURCES} ${EMBED_C} ${EMBED_WEB_C})
target_include_directories(ctbaapp PUBLIC ${CMAKE_SOURCE_DIR}/app)
target_link_libraries(ctbaapp PUBLIC bgcli PkgConfig::PLPLOT PkgConfig::MATIO PkgConfig::MHD Threads::Threads)

add_executable(ctba ${CMAKE_SOURCE_DIR}/app/ctba_main.c)
target_link_libraries(ctba PRIVATE ctbaapp)

# ---- tests (cmocka under CTest) --------------------------------------------------------
enable_testing()
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/test_*.c)
foreach(src ${TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/app ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ctbaapp PkgConfig::CMOCKA ${CMAKE_DL_LIBS})
  target_compile_definitions(${name} PRIVATE
    SOURCE_DIR="${CMAKE_SOURCE_DIR}" BG_EXE="$<TARGET_FILE:bg>" CTBA_EXE="$<TARGET_FILE:ctba>")
  add_dependencies(${name} bg ctba)
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES TIMEOUT 600)
endforeach()
# The application builds with only the public headers; the libraries export only what they declare.
add_test(NAME app_public_headers COMMAND sh ${CMAKE_SOURCE_DIR}/scripts/check-app-headers.sh ${CMAKE_C_COMPILER}
         ${CMAKE_SOURCE_DIR} ${PLPLOT_INCLUDE_DIRS} ${MATIO_INCLUDE_DIRS} ${JANSSON_INCLUDE_DIRS} ${UDUNITS_INCLUDE_DIRS})
add_test(NAME exports COMMAND sh ${CMAKE_SOURCE_DIR}/scripts/check-exports.sh $<TARGET_FILE:bgengine>
         $<TARGET_FILE:bgcli> ${CMAKE_SOURCE_DIR}/include)
# The engine's modules form layers: no include or call cycle, bg_int.h only in the facade.
add_test(NAME layers COMMAND sh ${CMAKE_SOURCE_DIR}/scripts/check-layers.sh ${CMAKE_SOURCE_DIR}/src $<TARGET_FILE:bgengine>)
# The design page in a real browser (Debian's chromium, driven by playwright-core from the npm install).
find_program(NODE node REQUIRED)
add_test(NAME serve_browser COMMAND ${NODE} ${CMAKE_SOURCE_DIR}/tests/browser_serve.js $<TARGET_FILE:ctba> ${WEB_BUILD}/node_modules
         WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
set_tests_properties(serve_browser PROPERTIES LABELS slow TIMEOUT 600)
file(GLOB TEST_SCRIPTS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/cli_*.sh)
foreach(src ${TEST_SCRIPTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME ${name} COMMAND sh ${src} $<TARGET_FILE:bg> $<TARGET_FILE:ctba> ${CMAKE_SOURCE_DIR}
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
endforeach()

# ---- install: the commands, the libraries, the public headers, man pages from --help ---------
include(GNUInstallDirs)
install(TARGETS bg ctba RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS bgengine bgcli ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES ${CMAKE_SOURCE_DIR}/include/bg.h ${CMAKE_SOURCE_DIR}/include/bg_cli.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
find_program(HELP2MAN help2man)
if(HELP2MAN)
  foreach(cmd bg ctba)
    if(cmd STREQUAL "bg")
      set(what "the bond-graph engine: causality, state equations, simulation, modes")
    else()
      set(what "K&C and handling of a twist-beam rear axle vehicle from its bond graph")
    endif()
    add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/${cmd}.1
      COMMAND ${HELP2MAN} --no-info --no-discard-stderr "--name=${what}" --output=${CMAKE_BINARY_DIR}/${cmd}.1
              $<TARGET_FILE:${cmd}>
      DEPENDS ${cmd} COMMENT "Man page ${cmd}.1 from ${cmd} --help" VERBATIM)
    list(APPEND MAN_PAGES ${CMAKE_BINARY_DIR}/${cmd}.1)
  endforeach()
  add_custom_target(man ALL DEPENDS ${MAN_PAGES})
  install(FILES ${MAN_PAGES} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(STATUS "help2man not found: no man pages")
endif()

# ---- benchmarks ------------------------------------------------------------------------
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/bench_*.c)
foreach(src ${BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/app)
  target_link_libraries(${name} PRIVATE ctbaapp ${CMAKE_DL_LIBS})
  target_compile_definitions(${name} PRIVATE SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endforeach()

# ---- fuzzing ---------------------------------------------------------------------------
if(CTBA_FUZZ)
  add_executable(fuzz_parser ${CMAKE_SOURCE_DIR}/fuzz/fuzz_parser.c ${BG_SOURCES})
  target_include_directories(fuzz_parser PRIVATE ${CMAKE_SOURCE_DIR}/include ${CMAKE_SOURCE_DIR}/src)
  target_compile_options(fuzz_parser PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_parser PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_parser PRIVATE PkgConfig::UDUNITS PkgConfig::LAPACKE ${LAPACK_LIB}
    ${SUN_CVODE} ${SUN_KINSOL} ${SUN_LSDENSE} ${SUN_MATDENSE} ${SUN_NVEC} m)
endif()
