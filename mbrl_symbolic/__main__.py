from mbrl_symbolic.cli import main

main()
