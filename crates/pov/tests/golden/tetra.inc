// ooze frame 7: surface mesh in POV-Ray coordinates (sim z negated, winding flipped)
#declare Fluid_Frame = 7;
#declare Fluid_Present = true;
#declare Fluid = mesh2 {
vertex_vectors { 4,
<0,0,0>,
<1,0,0>,
<0,1,0>,
<0,.1235,.5>
}
normal_vectors { 4,
<-.577,-.577,-.577>,
<1,0,0>,
<0,1,0>,
<0,0,1>
}
face_indices { 4,
<0,2,1>,
<0,1,3>,
<0,3,2>,
<1,2,3>
}
}
