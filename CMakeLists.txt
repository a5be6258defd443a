cmake_minimum_required(VERSION 3.25)
project(bipm VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(BIPM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(BIPM_TSAN "Build with ThreadSanitizer" OFF)
option(BIPM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(BIPM_FUZZ "Build libFuzzer targets (needs clang)" OFF)

if(BIPM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(BIPM_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(BIPM_FUZZ)
  # Coverage for libFuzzer plus ASan/UBSan in every library; the fuzz targets
  # (tests/fuzz) link libFuzzer's main themselves.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d dnn)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
# Debian's GeographicLib ships only a pkg-config file and a find module.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GEOGRAPHICLIB REQUIRED IMPORTED_TARGET geographiclib)

include(cmake/BipmHelpers.cmake)

add_subdirectory(lib)
add_subdirectory(apps)
if(BIPM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(BIPM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
