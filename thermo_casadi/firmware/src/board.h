/* Board logic entry points: power-on and one pass of the main loop. */
#ifndef BOARD_H
#define BOARD_H

void board_init(void);
void board_poll(void);

#endif
