bottom: 530
left: 379
right: 636
top: 251
