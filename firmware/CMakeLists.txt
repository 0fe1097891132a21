# ranged: the daemon, its unit tests and its benchmarks. CMake is the truth; the top-level Makefile is a front.
cmake_minimum_required(VERSION 3.18)
project(ranged VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(RANGED_WERROR "Treat warnings as errors (CI)" OFF)
option(RANGED_TESTS "Build the GoogleTest unit tests" ON)
option(RANGED_BENCH "Build the benchmark" ON)

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio video calib3d)
find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)

set(RANGED_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual
    -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
if(RANGED_WERROR)
  list(APPEND RANGED_WARNINGS -Werror)
endif()

# The config schema is one file read by the daemon (embedded here) and by rangecfg (the same file).
set(SCHEMA_JSON ${CMAKE_CURRENT_SOURCE_DIR}/schema/config.json)
set(SCHEMA_CPP ${CMAKE_CURRENT_BINARY_DIR}/generated/config_schema.cpp)
add_custom_command(
  OUTPUT ${SCHEMA_CPP}
  COMMAND ${CMAKE_COMMAND} -DIN=${SCHEMA_JSON} -DOUT=${SCHEMA_CPP} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_schema.cmake
  DEPENDS ${SCHEMA_JSON} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_schema.cmake
  COMMENT "Embedding the config schema")

# The web page (outputs.http), embedded the same way.
set(PAGE_HTML ${CMAKE_CURRENT_SOURCE_DIR}/web/index.html)
set(PAGE_CPP ${CMAKE_CURRENT_BINARY_DIR}/generated/http_page.cpp)
add_custom_command(
  OUTPUT ${PAGE_CPP}
  COMMAND ${CMAKE_COMMAND} -DIN=${PAGE_HTML} -DOUT=${PAGE_CPP} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_page.cmake
  DEPENDS ${PAGE_HTML} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_page.cmake
  COMMENT "Embedding the web page")

file(GLOB_RECURSE RANGED_LIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
# libgpiod: bookworm ships 1.6 (v1 API), trixie 2.x (v2 API). One backend file per API, chosen here.
pkg_check_modules(GPIOD REQUIRED IMPORTED_TARGET libgpiod)
if(GPIOD_VERSION VERSION_GREATER_EQUAL 2)
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/io/gpio_libgpiod_v1.cpp)
  message(STATUS "GPIO: libgpiod ${GPIOD_VERSION}, v2 backend")
else()
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/io/gpio_libgpiod_v2.cpp)
  message(STATUS "GPIO: libgpiod ${GPIOD_VERSION}, v1 backend")
endif()

# Fiducial markers (method = "marker") need OpenCV's aruco: the contrib module on bookworm (libopencv-contrib-dev,
# OpenCV 4.6), objdetect from OpenCV 4.7 on. AUTO builds them when found; OFF builds without (the config then
# refuses the method); ON fails the configure step without them.
set(RANGED_MARKERS AUTO CACHE STRING "ArUco/AprilTag markers: AUTO, ON or OFF")
set_property(CACHE RANGED_MARKERS PROPERTY STRINGS AUTO ON OFF)
set(RANGED_ARUCO_LIBS "")
if(NOT RANGED_MARKERS STREQUAL "OFF")
  if(OpenCV_VERSION VERSION_GREATER_EQUAL 4.7 AND TARGET opencv_objdetect)
    set(RANGED_ARUCO_LIBS opencv_objdetect)
  elseif(TARGET opencv_aruco)
    set(RANGED_ARUCO_LIBS opencv_aruco)
  elseif(RANGED_MARKERS STREQUAL "ON")
    message(FATAL_ERROR "RANGED_MARKERS=ON but OpenCV ${OpenCV_VERSION} has no aruco (install libopencv-contrib-dev)")
  endif()
endif()
if(RANGED_ARUCO_LIBS)
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/vision/marker_finder_none.cpp)
  message(STATUS "Markers: OpenCV ${OpenCV_VERSION} ${RANGED_ARUCO_LIBS}")
else()
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/vision/marker_finder_aruco.cpp)
  message(STATUS "Markers: none (OpenCV ${OpenCV_VERSION} without aruco)")
endif()

# libcamera (CSI cameras): compiled when found.
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
if(NOT LIBCAMERA_FOUND)
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/capture/libcamera_source.cpp
       ${CMAKE_CURRENT_SOURCE_DIR}/src/capture/camera_list_libcamera.cpp)
  message(STATUS "libcamera: not found; libcamera: sources are refused at start")
else()
  message(STATUS "libcamera: ${LIBCAMERA_VERSION}")
endif()

# libmosquitto (MQTT, [outputs.mqtt]): compiled when found; without it such a config is refused at start.
pkg_check_modules(MOSQUITTO IMPORTED_TARGET libmosquitto)
if(NOT MOSQUITTO_FOUND)
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/io/mqtt_sink.cpp)
  message(STATUS "MQTT: libmosquitto not found; [outputs.mqtt] is refused at start")
else()
  message(STATUS "MQTT: libmosquitto ${MOSQUITTO_VERSION}")
endif()

# cpp-httplib (the web page, [outputs.http]): compiled when found; without it such a config is refused at start.
pkg_check_modules(HTTPLIB IMPORTED_TARGET cpp-httplib)
if(NOT HTTPLIB_FOUND)
  list(REMOVE_ITEM RANGED_LIB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/io/http_sink.cpp)
  set(PAGE_CPP "")
  message(STATUS "HTTP: cpp-httplib not found; [outputs.http] is refused at start")
else()
  message(STATUS "HTTP: cpp-httplib ${HTTPLIB_VERSION}")
endif()

add_library(ranged_core STATIC ${RANGED_LIB_SOURCES} ${SCHEMA_CPP} ${PAGE_CPP})
target_include_directories(ranged_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(ranged_core PRIVATE ${RANGED_WARNINGS})
target_compile_definitions(ranged_core PUBLIC RANGED_VERSION="${PROJECT_VERSION}")
pkg_check_modules(MODBUS REQUIRED IMPORTED_TARGET libmodbus>=3.1.6)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
# Video files are read with FFmpeg's libraries directly: OpenCV's VideoCapture hides damaged frames
# (capture/av_video.hpp).
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)
target_link_libraries(ranged_core PUBLIC ${OpenCV_LIBS} ${RANGED_ARUCO_LIBS} PkgConfig::TOMLPP PkgConfig::MODBUS PkgConfig::GPIOD PkgConfig::SYSTEMD PkgConfig::FFMPEG nlohmann_json::nlohmann_json Threads::Threads)
# Library headers are not ours to fix: include them as system headers so our warning level applies to our code.
target_include_directories(ranged_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
if(HTTPLIB_FOUND)
  # Its pkg-config file compiles the header with OpenSSL support (CPPHTTPLIB_OPENSSL_SUPPORT) but names OpenSSL
  # only as a private requirement; the header's inline code calls OpenSSL itself (trixie's 0.18 does), so the
  # daemon links it too.
  pkg_check_modules(HTTPLIB_OPENSSL REQUIRED IMPORTED_TARGET openssl)
  target_link_libraries(ranged_core PUBLIC PkgConfig::HTTPLIB PkgConfig::HTTPLIB_OPENSSL)
  target_compile_definitions(ranged_core PUBLIC RANGED_HAVE_HTTP=1)
endif()
if(MOSQUITTO_FOUND)
  target_link_libraries(ranged_core PUBLIC PkgConfig::MOSQUITTO)
  target_compile_definitions(ranged_core PUBLIC RANGED_HAVE_MQTT=1)
endif()
if(LIBCAMERA_FOUND)
  target_link_libraries(ranged_core PUBLIC PkgConfig::LIBCAMERA)
  target_compile_definitions(ranged_core PUBLIC RANGED_HAVE_LIBCAMERA=1)
  # libcamera's headers, like OpenCV's, are not held to our warning level.
  target_include_directories(ranged_core SYSTEM PUBLIC ${LIBCAMERA_INCLUDE_DIRS})
endif()

add_executable(ranged src/main.cpp)
target_compile_options(ranged PRIVATE ${RANGED_WARNINGS})
target_link_libraries(ranged PRIVATE ranged_core)
# The daemon lands at build/ranged (the project's top-level build folder).
set_target_properties(ranged PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

if(RANGED_BENCH)
  file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp)
  add_executable(ranged_bench ${BENCH_SOURCES})
  target_compile_options(ranged_bench PRIVATE ${RANGED_WARNINGS})
  target_link_libraries(ranged_bench PRIVATE ranged_core)
  set_target_properties(ranged_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()

if(RANGED_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  file(GLOB UNIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/../tests/unit/*.cpp)
  add_executable(ranged_unit ${UNIT_SOURCES})
  target_compile_options(ranged_unit PRIVATE ${RANGED_WARNINGS})
  target_link_libraries(ranged_unit PRIVATE ranged_core GTest::gtest GTest::gtest_main)
  set_target_properties(ranged_unit PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  include(GoogleTest)
  gtest_discover_tests(ranged_unit WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/..)
endif()

include(GNUInstallDirs)
install(TARGETS ranged RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${SCHEMA_JSON} DESTINATION ${CMAKE_INSTALL_DATADIR}/ranged RENAME config.schema.json)
# The appliance: units and system files from systemd/ (paths as Debian's systemd expects them).
set(SYSTEMD_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../systemd)
# Where this release's systemd and udev look (bookworm: /lib/systemd/system, trixie: /usr/lib/...),
# from their pkg-config files; debhelper enables a unit only where the release keeps them.
pkg_get_variable(SYSTEMD_UNITDIR systemd systemdsystemunitdir)
pkg_get_variable(SYSTEMD_SYSUSERSDIR systemd sysusersdir)
pkg_get_variable(SYSTEMD_TMPFILESDIR systemd tmpfilesdir)
pkg_get_variable(UDEV_DIR udev udevdir)
if(NOT SYSTEMD_UNITDIR)
  set(SYSTEMD_UNITDIR /lib/systemd/system)
endif()
if(NOT SYSTEMD_SYSUSERSDIR)
  set(SYSTEMD_SYSUSERSDIR /usr/lib/sysusers.d)
endif()
if(NOT SYSTEMD_TMPFILESDIR)
  set(SYSTEMD_TMPFILESDIR /usr/lib/tmpfiles.d)
endif()
if(NOT UDEV_DIR)
  set(UDEV_DIR /lib/udev)
endif()
install(FILES ${SYSTEMD_DIR}/ranged.service DESTINATION ${SYSTEMD_UNITDIR})
install(FILES ${SYSTEMD_DIR}/ranged.sysusers DESTINATION ${SYSTEMD_SYSUSERSDIR} RENAME ranged.conf)
install(FILES ${SYSTEMD_DIR}/ranged.tmpfiles DESTINATION ${SYSTEMD_TMPFILESDIR} RENAME ranged.conf)
install(FILES ${SYSTEMD_DIR}/60-ranged.rules DESTINATION ${UDEV_DIR}/rules.d)
# `make install` on a running system keeps an edited config: the new default goes beside it as
# ranged.toml.dist. Into a DESTDIR (a package's staging root) it is always installed: there it is the conffile.
install(CODE "
  if(NOT \"\$ENV{DESTDIR}\" STREQUAL \"\" OR NOT EXISTS \"/etc/ranged/ranged.toml\")
    file(INSTALL DESTINATION \"/etc/ranged\" TYPE FILE FILES \"${SYSTEMD_DIR}/ranged.toml\")
  else()
    file(INSTALL DESTINATION \"/etc/ranged\" TYPE FILE RENAME \"ranged.toml.dist\" FILES \"${SYSTEMD_DIR}/ranged.toml\")
    message(STATUS \"Kept /etc/ranged/ranged.toml as it was; the new default config is /etc/ranged/ranged.toml.dist\")
  endif()
")
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/../docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} PATTERN man EXCLUDE)
# Man pages and completion, generated from the parsers by tools/gen_docs.py (committed, so a build needs no Python).
set(DOCS_MAN_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../docs/man)
set(COMPLETION_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../host/completion)
install(FILES ${DOCS_MAN_DIR}/rangecfg.1 DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
install(FILES ${DOCS_MAN_DIR}/ranged.8 DESTINATION ${CMAKE_INSTALL_MANDIR}/man8)
install(FILES ${COMPLETION_DIR}/rangecfg.bash DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions
        RENAME rangecfg)
install(FILES ${COMPLETION_DIR}/ranged.bash DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions
        RENAME ranged)
install(FILES ${COMPLETION_DIR}/_rangecfg DESTINATION ${CMAKE_INSTALL_DATADIR}/zsh/vendor-completions)

# make fuzz: libFuzzer on the Modbus request handler, the config and state readers and the web page's write
# bodies (needs clang: CXX=clang++-14).
option(RANGED_FUZZ "Build the libFuzzer target" OFF)
if(RANGED_FUZZ)
  add_executable(ranged_fuzz_modbus fuzz/fuzz_modbus_request.cpp src/io/modbus_handler.cpp src/io/register_map.cpp)
  target_include_directories(ranged_fuzz_modbus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_include_directories(ranged_fuzz_modbus SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_definitions(ranged_fuzz_modbus PRIVATE RANGED_VERSION="${PROJECT_VERSION}")
  target_compile_options(ranged_fuzz_modbus PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(ranged_fuzz_modbus PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(ranged_fuzz_modbus PRIVATE PkgConfig::MODBUS nlohmann_json::nlohmann_json)
  set_target_properties(ranged_fuzz_modbus PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  # The config loader (toml++, the schema, the rules) and the state folder's readers.
  add_executable(ranged_fuzz_config fuzz/fuzz_config.cpp src/config/loader.cpp src/net/endpoint.cpp src/common/control.cpp
                 ${SCHEMA_CPP})
  add_executable(ranged_fuzz_state fuzz/fuzz_state.cpp src/app/state_store.cpp src/common/control.cpp)
  foreach(t ranged_fuzz_config ranged_fuzz_state)
    target_include_directories(${t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
    target_include_directories(${t} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
    target_compile_options(${t} PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
    target_link_options(${t} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${t} PRIVATE PkgConfig::TOMLPP nlohmann_json::nlohmann_json)
    set_target_properties(${t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  endforeach()
  # The bodies of the web page's writes (io/http_writes), as a request reaches them.
  add_executable(ranged_fuzz_http fuzz/fuzz_http_write.cpp src/io/http_writes.cpp src/common/control.cpp)
  target_include_directories(ranged_fuzz_http PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_include_directories(ranged_fuzz_http SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_options(ranged_fuzz_http PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
  target_link_options(ranged_fuzz_http PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(ranged_fuzz_http PRIVATE nlohmann_json::nlohmann_json ${OpenCV_LIBS})
  set_target_properties(ranged_fuzz_http PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()
