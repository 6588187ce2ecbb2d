# Table of contents (Jupyter Book 1.x, jb-book format). List only files that exist: the build uses
# only_build_toc_files, so a listed file that is missing fails `make book`.
# The two middle parts are numbered (chapters 1-11, continuing across parts through
# use_multitoc_numbering in _config.yml), so figures and tables are numbered per chapter
# (Figure 10.2), apart from the paper's own figure numbers.

format: jb-book
root: book/intro
parts:
  - caption: Front matter
    chapters:
      - file: book/notation
      - file: notebooks/00_getting_started
  - caption: The model and the algorithm
    numbered: true
    chapters:
      - file: notebooks/01_network_and_mobility
      - file: notebooks/02_channel
      - file: notebooks/03_sensing_computing_energy
      - file: notebooks/04_problem
      - file: notebooks/05_theorem1
      - file: notebooks/06_pomdp_environment
      - file: notebooks/07_networks_cnn_kan
      - file: notebooks/08_happo
  - caption: Results
    numbered: true
    chapters:
      - file: notebooks/09_training_and_convergence
      - file: notebooks/10_uavs_and_cpu_frequency
      - file: notebooks/11_how_far_from_optimal
  - caption: Back matter
    chapters:
      - file: book/decisions
      - file: book/errata
      - file: book/reproducibility
      - file: book/execution_status
      - file: book/api
      - file: book/bibliography
