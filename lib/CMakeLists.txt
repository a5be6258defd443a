# Layers, lowest first. A library may only depend on those listed above it.
foreach(layer core geometry camera robotcar bev synth calib dataset infer)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/CMakeLists.txt)
    add_subdirectory(${layer})
  endif()
endforeach()
