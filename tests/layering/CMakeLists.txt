# The layering of lib/ (issue 19): no library includes a header of one above
# it. The check reads the #include lines; the fixture proves it can fail.
add_test(NAME layering
  COMMAND ${CMAKE_COMMAND} -DLIB_DIR=${PROJECT_SOURCE_DIR}/lib "-DLAYERS=${BIPM_LAYERS}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
add_test(NAME layering_catches_upward_include
  COMMAND ${CMAKE_COMMAND} -DLIB_DIR=${CMAKE_CURRENT_SOURCE_DIR}/fixture "-DLAYERS=core;bev"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
# It must fail for the right reason: the message names the file and layer.
set_tests_properties(layering_catches_upward_include PROPERTIES
  PASS_REGULAR_EXPRESSION "core/upward.h \\(core\\) includes bev, a higher layer")
