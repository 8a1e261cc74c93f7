// ooze scene (POV-Ray 3.6). Generated; edits are overwritten by `ooze render`.
// All frames: cd RUN_DIR/frames && povray ../pov/scene.ini
// One frame:  cd RUN_DIR/frames && povray ../pov/scene.ini +SF12 +EF12
// Coordinates are POV-Ray's (left-handed): sim z is negated.
#version 3.6;
global_settings { assumed_gamma 1.0 max_trace_level 10 }
#ifndef (Ooze_Frame) #declare Ooze_Frame = frame_number; #end
#include concat("frame_", str(Ooze_Frame, -4, 0), ".inc")
camera {
  perspective
  location <0,2.5,-9>
  right x*image_width/image_height
  up y
  angle 45
  look_at <0,1.6,0>
}
light_source { <-6,10,-8> color rgb <1,1,1> }
light_source { <7,4,-6> color rgb <.35,.35,.35> shadowless }
background { color rgb <.7,.8,.95> }
plane {
  y, 0
  pigment { checker color rgb <.85,.85,.82> color rgb <.6,.6,.58> scale .5 }
  finish { ambient .25 diffuse .7 }
}
#declare Fluid_Texture = texture {
  pigment { color rgb <.9,.12,.18> filter .6 }
  finish { ambient .05 diffuse .35 specular .9 roughness .003 reflection .08 }
}
#declare Fluid_Interior = interior { ior 1.35 }
#if (Fluid_Present)
  object { Fluid texture { Fluid_Texture } interior { Fluid_Interior } }
#end
