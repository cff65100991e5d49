from tiltcan.cli import console_main

console_main()
