#set initial.theta_deg[3]=10
#set arm.links[3]={length: 0.5}
#set simulation.on_impact=rebound
trajectory: {quintic: {end_point: [1.5, 0.5], duration: 0.5}}
walls: [{point: [2, 0], normal: [-1, 0]}]
arm: {links: [{}, {}, {}], gravity: [0, -9.81]}
initial: {theta_deg: [90, -90, 0]}
