# Layers, lowest first. A library may only depend on those listed above it.
set(BIPM_LAYERS core image geometry camera robotcar bev synth calib dataset infer
    CACHE INTERNAL "the libraries of lib/, lowest layer first")
foreach(layer ${BIPM_LAYERS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/CMakeLists.txt)
    add_subdirectory(${layer})
  endif()
endforeach()
