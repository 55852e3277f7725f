name: café
trajectory: {bang_bang: {acceleration: [1, 0]}}
