// Compiled only to hold the precompiled headers of cmake/BipmHelpers.cmake.
