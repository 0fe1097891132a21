# Cross build for arm64 (Raspberry Pi 4/5 class boards) on an amd64 Debian whose arm64 -dev packages are
# installed through multiarch (dpkg --add-architecture arm64; crossbuild-essential-arm64). The tests run
# under qemu-user: CMake and ctest start every target binary through the emulator.
#
#   cmake -S firmware -B build-arm64 -DCMAKE_TOOLCHAIN_FILE=firmware/cmake/aarch64-linux-gnu.cmake
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
find_program(RANGED_QEMU_AARCH64 NAMES qemu-aarch64-static qemu-aarch64)
if(RANGED_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR ${RANGED_QEMU_AARCH64})
endif()
# The build machine's pkg-config, reading only the arm64 .pc files.
set(ENV{PKG_CONFIG_LIBDIR} "/usr/lib/aarch64-linux-gnu/pkgconfig:/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_PATH} "")
