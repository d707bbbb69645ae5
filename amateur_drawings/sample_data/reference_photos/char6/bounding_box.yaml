bottom: 629
left: 226
right: 790
top: 277
